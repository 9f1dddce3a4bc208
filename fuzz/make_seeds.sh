#!/usr/bin/env bash
# Writes a small seed corpus for the mesh-reader fuzzers into DIR/{obj,ply,off,gltf}.
set -euo pipefail
dir=${1:?usage: make_seeds.sh DIR}
mkdir -p "$dir"/obj "$dir"/ply "$dir"/off "$dir"/gltf
printf 'v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\ng a\nusemtl m\nf 1/1/1 2/2/1 3/3/1 4/1/1\nf -1 -2 -3\n' > "$dir"/obj/quad.obj
printf 'newmtl m\nKd 1 0 0\nKa 0 0 0\nNs 10\nd 0.5\nillum 2\nTr 1\nmap_Kd -s 1 1 1 t.png\nmap_Kd t.png\nmtllib fuzz.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n' > "$dir"/obj/mtl.obj
printf 'v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\no x\nf 1//1 2//1 3//1\nvn 0 0 1\ns 1\nl 1 2\n' > "$dir"/obj/colour.obj
printf 'ply\nformat ascii 1.0\ncomment c\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty float s\nproperty float t\nelement face 1\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\nend_header\n0 0 0 255 0 0 0 0\n1 0 0 0 255 0 1 0\n0 1 0 0 0 255 0 1\n3 0 1 2 6 0 0 1 0 0 1\n' > "$dir"/ply/ascii.ply
{ printf 'ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n'
  printf '\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x80\x3f\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x80\x3f\x00\x00\x00\x00'
  printf '\x03\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00'; } > "$dir"/ply/le.ply
{ printf 'ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list ushort uint vertex_index\nelement extra 1\nproperty list int short junk\nend_header\n'
  printf '\x00\x00\x00\x00\x00\x00\x00\x00%.0s' 1 2 3 4
  printf '\x3f\xf0\x00\x00\x00\x00\x00\x00'
  printf '\x00\x00\x00\x00\x00\x00\x00\x00%.0s' 1 2
  printf '\x3f\xf0\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00'
  printf '\x00\x03\x00\x00\x00\x00\x00\x00\x00\x01\x00\x00\x00\x02'
  printf '\x00\x00\x00\x01\x00\x07'; } > "$dir"/ply/be.ply
printf 'OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 2 0 3\n' > "$dir"/off/tetra.off
printf 'COFF # c\n4 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n0 1 0 1 1 1 1\n4 0 1 2 3 1 0 0\n' > "$dir"/off/coff.off
printf 'NOFF 3 1\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n' > "$dir"/off/noff.off
printf '{"asset":{"version":"2.0"},"buffers":[{"byteLength":48,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAABAAIAAAA="}],"bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":6}],"accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}],"meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"scene":0}' > "$dir"/gltf/tri.gltf
echo "seed corpus in $dir"
