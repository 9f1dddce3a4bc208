#!/usr/bin/env bash
# Builds the .deb packages with CPack, checks the runtime package's computed Depends, unpacks it
# into a temporary root with dpkg -x and runs `dragd3d --version` and the example edit from there.
#   deb_test.sh BUILD_DIR SOURCE_DIR DATA_DIR
# Exit 77 (CTest: skipped) when dpkg-deb is not installed.
set -euo pipefail
build=$1 src=$2 data=$3
command -v dpkg-deb >/dev/null || { echo "deb_test: dpkg-deb not installed: skipped"; exit 77; }
work=$(mktemp -d /tmp/dragd3d-deb-XXXXXX)
trap 'rm -rf "$work"' EXIT
(cd "$work" && cpack --config "$build/CPackConfig.cmake" -B "$work/packages" >"$work/cpack.log") \
  || { cat "$work/cpack.log"; exit 1; }
version=$(sed -n 's/^set(CPACK_PACKAGE_VERSION "\(.*\)")$/\1/p' "$build/CPackConfig.cmake")
deb="$work/packages/dragd3d_${version}_amd64.deb"
test -f "$deb" || { echo "deb_test: no $deb; cpack made: $(ls "$work/packages")"; exit 1; }
test -f "$work/packages/dragd3d-dev_${version}_amd64.deb"
depends=$(dpkg-deb -f "$deb" Depends)
echo "Depends: $depends"
for lib in libtorch libcholmod libc6 libstdc++; do
  grep -q "$lib" <<<"$depends" || { echo "deb_test: Depends lacks $lib"; exit 1; }
done
dpkg -x "$deb" "$work/root"
bin="$work/root/usr/bin/dragd3d"
"$bin" --version | tee "$work/version.txt"
grep -q "^dragd3d $version (commit " "$work/version.txt"
grep -q "^LibTorch " "$work/version.txt"
grep -q "^CUDA: " "$work/version.txt"
# The packaged example, beside the CGAL demo meshes it reads (as the README's Install section
# sets it up), run by the packaged binary.
mkdir -p "$work/edit"
cp -r "$work/root/usr/share/dragd3d/examples" "$work/edit/examples"
ln -s "$data" "$work/edit/data"
"$bin" edit "$work/edit/examples/elephant_trunk.json" --iterations 100 --out "$work/edit/out" --quiet
test -f "$work/edit/out/elephant.off" || { ls "$work/edit/out"; exit 1; }
echo "deb_test: example edit from the unpacked package OK"
# The Blender add-on's zip, with the package folder at its top (what Blender's installer expects).
zip="$work/root/usr/share/dragd3d/blender/dragd3d_blender.zip"
test -f "$zip" || { echo "deb_test: the package lacks usr/share/dragd3d/blender/dragd3d_blender.zip"; exit 1; }
/usr/bin/python3 - "$zip" <<'EOF'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
for want in ("dragd3d_blender/__init__.py", "dragd3d_blender/blender_manifest.toml"):
    if want not in names:
        sys.exit(f"deb_test: {sys.argv[1]} lacks {want} (has {names})")
EOF
echo "deb_test: the Blender add-on's zip is in the package"

# python3-dragd3d (when the module is built): its Depends, and `import dragd3d` from the unpacked
# package reporting the binary's version.
pydeb="$work/packages/python3-dragd3d_${version}_amd64.deb"
if grep -q 'CPACK_COMPONENTS_ALL.*python' "$build/CPackConfig.cmake"; then
  test -f "$pydeb" || { echo "deb_test: no $pydeb; cpack made: $(ls "$work/packages")"; exit 1; }
  pydepends=$(dpkg-deb -f "$pydeb" Depends)
  echo "python3-dragd3d Depends: $pydepends"
  for dep in "dragd3d (= $version)" python3-torch libtorch; do
    grep -qF "$dep" <<<"$pydepends" || { echo "deb_test: python3-dragd3d's Depends lacks $dep"; exit 1; }
  done
  dpkg -x "$pydeb" "$work/pyroot"
  site=$(cd "$work/pyroot" && ls -d usr/lib/python3*/dist-packages)
  pyversion=$(cd "$work" && PYTHONPATH="$work/pyroot/$site" /usr/bin/python3 -c "import dragd3d; print(dragd3d.__version__)")
  test "dragd3d $pyversion" = "$(head -1 "$work/version.txt")" || { echo "deb_test: module $pyversion != binary"; exit 1; }
  echo "deb_test: import dragd3d from the unpacked python3-dragd3d OK ($pyversion)"
fi
