#!/usr/bin/env bash
# Packs every Debian package the full build and its tests need (CHOLMOD + BLAS/LAPACK, Eigen, spdlog,
# fmt, tinyobjloader, tinygltf, stb, nlohmann-json, CLI11, cpp-httplib, GTest/GMock, Google
# Benchmark, CGAL + Boost/GMP/MPFR) into DIR as an unpacked prefix (DIR/usr/...), for a machine
# with a compiler, CMake and LibTorch but none of the -dev packages (docs/gpu.md). Never packs the
# compiler, libc, libstdc++/libgcc/libgomp or LibTorch. Configure there with
# -DDRAGD3D_DEPS_PREFIX=DIR; DIR/env.sh sets LD_LIBRARY_PATH instead of the RPATH.
#   scripts/gpu-pack.sh DIR             pack (replaces DIR; built in DIR.tmp, then renamed)
#   scripts/gpu-pack.sh --no-cgal DIR   without CGAL/Boost/GMP/MPFR (needs an optional baseline)
# Environment: GPU_PACK_LIMIT_MIB (default 48: fail above it), GPU_PACK_CACHE (the downloaded
# .debs, default ~/.cache/dragd3d/gpu-pack-debs; never inside DIR).
set -euo pipefail
export LC_ALL=C
cd "$(dirname "$0")/.."
root=$(pwd)
me=gpu-pack.sh

cgal=1; dir=""
for arg in "$@"; do
  case "$arg" in
    --no-cgal) cgal=0 ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    -*) echo "$me: unknown option '$arg' (see --help)" >&2; exit 2 ;;
    *) [ -z "$dir" ] || { echo "$me: one DIR only (got '$dir' and '$arg')" >&2; exit 2; }; dir=$arg ;;
  esac
done
[ -n "$dir" ] || { echo "$me: missing DIR (see --help)" >&2; exit 2; }
for tool in apt-get apt-cache dpkg-deb readelf objdump g++ du; do
  command -v "$tool" >/dev/null || { echo "$me: needs '$tool' on PATH" >&2; exit 3; }
done
limit_mib=${GPU_PACK_LIMIT_MIB:-48}
cache=${GPU_PACK_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/dragd3d/gpu-pack-debs}
mkdir -p "$(dirname "$dir")"
dir=$(cd "$(dirname "$dir")" && pwd)/$(basename "$dir")
case "$dir" in /|/usr|/usr/*|"$root") echo "$me: refusing to write to '$dir'" >&2; exit 2 ;; esac
mkdir -p "$cache"
cache=$(cd "$cache" && pwd)
case "$cache/" in "$dir"/*) echo "$me: GPU_PACK_CACHE must not be inside DIR" >&2; exit 2 ;; esac
multiarch=x86_64-linux-gnu
lib=usr/lib/$multiarch

# What is packed. Shared libraries come with their run-time dependencies; whatever one NEEDs that
# is neither here nor in `system_libs` fails the check below.
packages=(
  # CHOLMOD (SuiteSparse's headers + the libraries it loads), the reference BLAS/LAPACK (OpenBLAS
  # is 43 MB) and the Fortran runtime LAPACK needs
  libsuitesparse-dev libcholmod3 libsuitesparseconfig5 libamd2 libcamd2 libcolamd2 libccolamd2
  libmetis5 libblas3 liblapack3 libgfortran5 libquadmath0
  libeigen3-dev
  libspdlog-dev libspdlog1.10 libfmt-dev libfmt9
  libtinyobjloader-dev libtinyobjloader2rc10
  libtinygltf-dev libtinygltf2d libstb-dev libstb0   # libtinygltf.so NEEDs libstb.so.0
  nlohmann-json3-dev libcli11-dev
  libcpp-httplib-dev   # only httplib.h, which find_path requires (see docs/gpu.md)
  libgtest-dev libgmock-dev libbenchmark-dev libbenchmark1debian
)
cgal_packages=(libcgal-dev libboost1.74-dev libgmp-dev libgmp10 libgmpxx4ldbl libmpfr-dev libmpfr6)
[ "$cgal" = 1 ] && packages+=("${cgal_packages[@]}")
# Provided by the target machine's compiler and C library: never packed.
system_libs=" libc.so.6 libm.so.6 libpthread.so.0 libdl.so.2 librt.so.1 ld-linux-x86-64.so.2 libstdc++.so.6 libgcc_s.so.1 libgomp.so.1 "
# Static libraries kept: Debian ships GTest/GMock and benchmark_main only as archives.
keep_static=" libgtest.a libgtest_main.a libgmock.a libgmock_main.a libbenchmark_main.a "

# 1. Download (cached by exact version).
echo "==> $me: ${#packages[@]} packages into $dir (cache $cache)"
sandbox=()
[ "$(id -u)" -eq 0 ] && sandbox=(-o APT::Sandbox::User=root)
declare -A deb version
fetch=()
for p in "${packages[@]}"; do
  v=$(apt-cache policy "$p" 2>/dev/null | awk '/Candidate:/ {print $2}')
  if [ -z "$v" ] || [ "$v" = "(none)" ]; then
    echo "$me: no candidate version of '$p' in the apt lists (run apt-get update)" >&2; exit 3
  fi
  version[$p]=$v
  f=$(compgen -G "$cache/${p}_${v//:/%3a}_*.deb" | head -n1 || true)
  if [ -n "$f" ]; then deb[$p]=$f; else fetch+=("$p=$v"); fi
done
if [ ${#fetch[@]} -gt 0 ]; then
  echo "==> downloading ${#fetch[@]} .debs"
  (cd "$cache" && apt-get download -q "${sandbox[@]}" "${fetch[@]}" >/dev/null) ||
    { echo "$me: apt-get download failed for: ${fetch[*]}" >&2; exit 3; }
  for p in "${packages[@]}"; do
    [ -n "${deb[$p]:-}" ] && continue
    v=${version[$p]}
    deb[$p]=$(compgen -G "$cache/${p}_${v//:/%3a}_*.deb" | head -n1 || true)
    [ -n "${deb[$p]}" ] || { echo "$me: apt-get download left no .deb for $p=$v in $cache" >&2; exit 3; }
  done
fi

# 2. Extract each package into its own stage (for per-package sizes), prune, then merge.
tmp=$dir.tmp
rm -rf "$tmp"
mkdir -p "$tmp/.stage"
trap 'rm -rf "$tmp"' EXIT
# Does anything in the project include Eigen's unsupported/ modules?
eigen_unsupported=0
grep -rqE '#\s*include\s*[<"]unsupported/' src tests bench app fuzz 2>/dev/null && eigen_unsupported=1
for p in "${packages[@]}"; do
  s=$tmp/.stage/$p
  mkdir -p "$s"
  dpkg-deb -x "${deb[$p]}" "$s"
  rm -rf "$s"/usr/share/{doc,doc-base,man,info,locale,lintian,bug,bash-completion} "$s"/usr/src
  while IFS= read -r -d '' a; do
    case "$keep_static" in *" $(basename "$a") "*) ;; *) rm -f "$a" ;; esac
  done < <(find "$s" -name '*.a' -print0)
  [ "$p" = libeigen3-dev ] && [ "$eigen_unsupported" = 0 ] && rm -rf "$s/usr/include/eigen3/unsupported"
done

# CGAL (45 MB of headers) and Boost (130 MB) keep only what the project's CGAL includes reach: the
# preprocessor's dependency list for a file of those includes, as g++ (C++17 and C++20, with and
# without NDEBUG) and clang++ see it, with CGAL's compile definitions; Boost's config/ whole.
if [ "$cgal" = 1 ]; then
  scan=$tmp/.scan
  mkdir -p "$scan"
  {
    echo '#include <CGAL/config.h>'
    echo '#include <CGAL/version.h>'
    echo '#include <boost/version.hpp>'
    grep -rhoE '^\s*#\s*include\s*<(CGAL|boost)/[^>]+>' src tests bench app fuzz 2>/dev/null |
      sed -E 's/^\s*#\s*include\s*/#include /' | sort -u
  } > "$scan/tu.cpp"
  inc=()
  for p in "${packages[@]}"; do
    for d in usr/include usr/include/eigen3 usr/include/$multiarch; do
      [ -d "$tmp/.stage/$p/$d" ] && inc+=(-isystem "$tmp/.stage/$p/$d")
    done
  done
  defs=(-DCGAL_EIGEN3_ENABLED -DCGAL_USE_GMPXX=1)
  variants=("g++ -std=c++20 -frounding-math -DNDEBUG" "g++ -std=c++20 -frounding-math"
    "g++ -std=c++17 -frounding-math -DNDEBUG")
  command -v clang++ >/dev/null && variants+=("clang++ -std=c++20 -DNDEBUG")
  i=0
  for v in "${variants[@]}"; do
    read -r -a cmd <<<"$v"
    i=$((i + 1))
    if ! nice -n 19 "${cmd[@]}" "${defs[@]}" "${inc[@]}" -E -M -MF "$scan/$i.d" "$scan/tu.cpp" \
        -o /dev/null 2>"$scan/$i.err"; then
      echo "$me: preprocessing the project's CGAL includes failed ($v):" >&2
      head -n 5 "$scan/$i.err" >&2; exit 4
    fi
  done
  deps() { sed -e 's/\\$//' -e 's/ /\n/g' "$scan"/*.d; }
  deps | grep -F "$tmp/.stage/" | sort -u > "$scan/keep"
  # A header of some package not packed here (zlib, TBB, ...) that CGAL picks up when present.
  host=$(deps | grep -E '^/usr/(local/)?include/' |
    grep -vE '^/usr/include/(c\+\+|'$multiarch'/c\+\+)/' | sort -u || true)
  if [ -n "$host" ]; then
    # shellcheck disable=SC2086
    leaked=$(dpkg -S $host 2>/dev/null | cut -d: -f1 | tr ',' '\n' | sed 's/ //g' | sort -u |
      grep -vE '^(libc6-dev|linux-libc-dev|libstdc\+\+-[0-9]+-dev|libgcc-[0-9]+-dev|libcrypt-dev)$' || true)
    [ -z "$leaked" ] || echo "warning: $me: CGAL's headers here also read headers of: ${leaked//$'\n'/ }" >&2
  fi
  for p in libcgal-dev libboost1.74-dev; do
    s=$tmp/.stage/$p
    find "$s/usr/include" -type f ! -path '*/include/boost/config/*' | sort |
      comm -23 - "$scan/keep" | tr '\n' '\0' | xargs -0 -r rm -f
    find "$s/usr/include" -depth -type d -empty -delete
  done
  rm -rf "$scan"
fi

declare -A size
for p in "${packages[@]}"; do
  size[$p]=$(du -sb "$tmp/.stage/$p" | cut -f1)
  cp -alf "$tmp/.stage/$p/." "$tmp/"
done
rm -rf "$tmp/.stage"

# Symlinks: absolute ones made relative (or dropped when they leave DIR), the BLAS/LAPACK
# alternatives that update-alternatives would make, then every dangling one dropped (SuiteSparse's
# dev links to the UMFPACK/SPQR/... libraries that are not packed).
while IFS= read -r -d '' l; do
  t=$(readlink "$l")
  case "$t" in
    /*) if [ -e "$tmp$t" ]; then ln -sfnr "$tmp$t" "$l"; else rm -f "$l"; fi ;;
  esac
done < <(find "$tmp" -type l -print0)
for alt in blas/libblas.so.3 lapack/liblapack.so.3; do
  [ -e "$tmp/$lib/$alt" ] && ln -sfn "$alt" "$tmp/$lib/$(basename "$alt")"
done
dangling=$(find "$tmp" -xtype l | wc -l)
find "$tmp" -xtype l -delete
find "$tmp" -depth -type d -empty -delete

# Every shared library's NEEDED entries resolve inside DIR or to the machine's own runtime.
libdirs=("$tmp/$lib" "$tmp/$lib/blas" "$tmp/$lib/lapack")
missing=()
while IFS= read -r -d '' so; do
  readelf -h "$so" >/dev/null 2>&1 || continue
  for n in $(readelf -d "$so" 2>/dev/null | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p'); do
    case "$system_libs" in *" $n "*) continue ;; esac
    found=0
    for d in "${libdirs[@]}"; do [ -e "$d/$n" ] && found=1; done
    [ "$found" = 1 ] || missing+=("${so#"$tmp/"} needs $n")
  done
done < <(find "$tmp/$lib" -type f -name '*.so*' -print0)
if [ ${#missing[@]} -gt 0 ]; then
  echo "$me: unresolved shared-library dependencies (add their package):" >&2
  printf '  %s\n' "${missing[@]}" >&2; exit 5
fi
# The newest symbol versions the packed binaries need from the target's libc and libstdc++.
req=$(find "$tmp/$lib" -type f -name '*.so*' -exec objdump -T {} + 2>/dev/null |
  grep -oE '\b(GLIBC|GLIBCXX|CXXABI|GCC)_[0-9][0-9.]*' | sort -u |
  awk -F_ '{ if (!($1 in m)) m[$1] = $2; else { split(m[$1], a, "."); split($2, b, ".");
    for (i = 1; i <= 4; i++) { if ((b[i] + 0) > (a[i] + 0)) { m[$1] = $2; break } if ((b[i] + 0) < (a[i] + 0)) break } } }
    END { for (k in m) printf "%s_%s ", k, m[k] }')

# 4. env.sh and MANIFEST.txt.
cat > "$tmp/env.sh" <<'EOF'
# Source me (bash): puts the packed shared libraries on LD_LIBRARY_PATH, for programs built without
# -DDRAGD3D_DEPS_PREFIX's RPATH, and sets DRAGD3D_DEPS_PREFIX to this folder. Prints nothing.
_dragd3d_deps=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)
for _d in lapack blas .; do
  _d=$_dragd3d_deps/usr/lib/x86_64-linux-gnu/$_d
  _d=${_d%/.}
  case ":${LD_LIBRARY_PATH:-}:" in *":$_d:"*) ;; *) LD_LIBRARY_PATH=$_d${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH} ;; esac
done
export LD_LIBRARY_PATH
export DRAGD3D_DEPS_PREFIX=$_dragd3d_deps
unset _d _dragd3d_deps
EOF
for p in "${packages[@]}"; do echo "$p=${version[$p]}"; done | sort > "$tmp/MANIFEST.txt"
echo "$req" | tr ' ' '\n' | sed '/^$/d' | sort > "$tmp/REQUIRES.txt"

# 3. Size check and summary.
total=$(du -sb "$tmp" | cut -f1)
mib() { awk -v b="$1" 'BEGIN { printf "%.2f", b / 1048576 }'; }
top=$(for p in "${packages[@]}"; do echo "${size[$p]} $p"; done | sort -rn)
echo "==> packed (extracted and pruned):"
echo "$top" | while read -r b p; do printf '  %8s MiB  %s=%s\n' "$(mib "$b")" "$p" "${version[$p]}"; done
printf '  %8s MiB  total (limit %s MiB); %s dangling links dropped\n' "$(mib "$total")" "$limit_mib" "$dangling"
echo "    needs on the target: $req"
if [ "$total" -gt $((limit_mib * 1048576)) ]; then
  big=$(echo "$top" | head -n 3 | while read -r b p; do printf '%s (%s MiB) ' "$p" "$(mib "$b")"; done)
  echo "$me: $(mib "$total") MiB is over the ${limit_mib} MiB limit; biggest: ${big% }" >&2
  exit 6
fi
trap - EXIT
rm -rf "$dir"
mv "$tmp" "$dir"
echo "==> $dir: configure with -DDRAGD3D_DEPS_PREFIX=$dir (or source $dir/env.sh)"
