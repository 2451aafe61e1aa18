#!/usr/bin/env bash
# Refresh the KaTeX copy that renders the site's mathematics in the browser, offline (no CDN).
# Only the minified script, its style sheet, the WOFF2 fonts and the licence are kept.
# Usage: bash docs/scripts/vendor_katex.sh [VERSION]
set -euo pipefail
version="${1:-0.16.22}"
here="$(cd "$(dirname "$0")/.." && pwd)"
target="$here/assets/katex"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "katex@$version" >/dev/null && tar xzf "katex-$version.tgz")
rm -rf "$target"
mkdir -p "$target/fonts"
cp "$tmp/package/dist/katex.min.js" "$tmp/package/dist/katex.min.css" "$tmp/package/LICENSE" "$target/"
cp "$tmp/package/dist/fonts/"*.woff2 "$target/fonts/"
echo "$version" > "$target/VERSION"
echo "KaTeX $version copied into $target"
