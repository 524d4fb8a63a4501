#!/usr/bin/env bash
# Refresh the Swagger UI and ReDoc files that /docs and /redoc serve from the package
# (api/static/vendor/), from the npm registry at the pinned versions. Not run by make:
# the files are committed, so the service needs no network at run time.
set -euo pipefail
SWAGGER_UI_VERSION=5.36.0
REDOC_VERSION=2.5.4
here="$(cd "$(dirname "$0")/.." && pwd)"
dest="$here/api/static/vendor"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
npm pack --silent "swagger-ui-dist@$SWAGGER_UI_VERSION" "redoc@$REDOC_VERSION" >/dev/null
mkdir swagger redoc
tar xzf "swagger-ui-dist-$SWAGGER_UI_VERSION.tgz" -C swagger
tar xzf "redoc-$REDOC_VERSION.tgz" -C redoc
s=swagger/package r=redoc/package
mkdir -p "$dest/swagger-ui" "$dest/redoc"
cp "$s/swagger-ui-bundle.js" "$s/swagger-ui-bundle.js.LICENSE.txt" "$s/swagger-ui.css" "$s/favicon-32x32.png" \
   "$s/LICENSE" "$s/NOTICE" "$dest/swagger-ui/"
cp "$r/bundles/redoc.standalone.js" "$r/bundles/redoc.standalone.js.LICENSE.txt" "$r/LICENSE" "$dest/redoc/"
echo "swagger-ui-dist $SWAGGER_UI_VERSION and redoc $REDOC_VERSION copied to $dest"
(cd "$dest" && sha256sum swagger-ui/* redoc/*)
