// Typesets the mathematics that pymdownx.arithmatex (generic mode) marks with the class
// "arithmatex", using the KaTeX copy shipped in assets/katex (no network needed).
(function () {
  "use strict";
  var DELIMITERS = /^\\[([]|\\[)\]]$/g;

  function typeset(root) {
    root.querySelectorAll(".arithmatex").forEach(function (element) {
      if (element.getAttribute("data-typeset") === "yes") {
        return;
      }
      var tex = element.textContent.trim().replace(DELIMITERS, "");
      katex.render(tex, element, {
        displayMode: element.tagName === "DIV",
        throwOnError: false,
        errorColor: "#cc0000",
      });
      element.setAttribute("data-typeset", "yes");
    });
  }

  if (typeof document$ !== "undefined") {
    document$.subscribe(function () { typeset(document.body); });  // Material's page-load stream
  } else {
    document.addEventListener("DOMContentLoaded", function () { typeset(document.body); });
  }
})();
