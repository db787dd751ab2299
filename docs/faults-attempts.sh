#!/bin/bash
# Rerun of issue 16's numbered attempts, as written. W = workbench; sphere.txt = a 20^3 sphere.
# Run from the repository as root (it mounts a bind mount and a 64 KiB tmpfs): bash docs/faults-attempts.sh
W=${W:-workbench}; PY=${PY:-python3}
T=$(mktemp -d); cd $T
printf "20 20 20\n1 1\n1\n100\nxx*yy*+zz*+a1-\n" > sphere.txt
run() { local label="$1"; shift; local s=$(date +%s.%N); "$@" > $T/out.txt 2> $T/err.txt; local rc=$?; local e=$(date +%s.%N)
  printf "%-60s rc=%s %5.2fs lines=%s | %s\n" "$label" "$rc" "$(echo "$e - $s" | bc)" "$(wc -l < $T/err.txt)" "$(head -c 150 $T/err.txt | head -1)"; }
echo "== 1 memory"
run "render --size 2000 --samples 256" $W render sphere.txt -o s.png --size 2000 --samples 256
run "render --size 16384" $W render sphere.txt -o s.png --size 16384
run "render --grid 1600" $W render sphere.txt -o s.png --grid 1600
run "demo --grid 5000" $W demo -o d5 --grid 5000 --no-interactive
run "atlas --grid 100000" $W atlas --from torus --count 10 --grid 100000 -o a5
run "atlas --size 100000" $W atlas --from torus --count 10 --size 100000 -o a5
echo "== 2 volume files"
$PY - <<'PY'
import gzip, zlib
head = b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2000 2000 2000\n"
open('ascii.nrrd','wb').write(head + b"encoding: ascii\n\n1 2 3\n")
open('gzip.nrrd','wb').write(head + b"encoding: gzip\n\n" + gzip.compress(b"\0"*100))
open('ascii.vti','wb').write(b'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1">\n<ImageData WholeExtent="0 1999 0 1999 0 1999" Origin="0 0 0" Spacing="1 1 1">\n<Piece Extent="0 1999 0 1999 0 1999"><PointData Scalars="s">\n<DataArray type="Float32" Name="s" format="ascii">1 2 3</DataArray>\n</PointData></Piece></ImageData></VTKFile>\n')
b = zlib.compress(b"\0"*10)
open('c2000.mha','wb').write(b"ObjectType = Image\nNDims = 3\nDimSize = 2000 2000 2000\nElementType = MET_FLOAT\nCompressedData = True\nCompressedDataSize = %d\nElementDataFile = LOCAL\n" % len(b) + b)
b = zlib.compress(b"\1"*40)
open('c1000.mha','wb').write(b"ObjectType = Image\nNDims = 3\nDimSize = 1000 1000 1000\nElementType = MET_UCHAR\nCompressedData = True\nCompressedDataSize = %d\nElementDataFile = LOCAL\n" % len(b) + b)
open('empty.vti','wb').write(b'')
open('hostile.vti','wb').write(b'<?xml version="1.0"?>\n<VTKFile type="ImageData"><ImageData WholeExtent="0 1 0 1"><Piece>')
open('garbage.vti','wb').write(b'<?xml version="1.0"?>\n<VTKFile type="ImageData"><<<>>>&&&')
PY
for f in ascii.nrrd gzip.nrrd ascii.vti c2000.mha c1000.mha empty.vti hostile.vti garbage.vti; do run "render $f" $W render $f --iso .5 -o v.png; done
echo "== 3 outputs"
mkfifo fifo
$PY -c "
import numpy as np; (np.arange(20**3,dtype=np.float32)/8000).tofile('d.raw')
open('d.mhd','w').write('ObjectType = Image\nNDims = 3\nDimSize = 20 20 20\nElementType = MET_FLOAT\nElementDataFile = d.raw\n')"
run "render -o /dev/null" $W render sphere.txt -o /dev/null
ls -l /dev/null | sed 's/^/    /'
run "render -o FIFO" $W render sphere.txt -o fifo
run "render d.mhd --iso .5 -o d.raw" $W render d.mhd --iso .5 -o d.raw
$W atlas --from torus --count 4 --size 32 --grid 12 --sheet 2x2 -o D -q > /dev/null 2>&1
sha_before=$(sha256sum D/sheet-0001.txt)
run "atlas --from D/sheet-0001.txt -o D" $W atlas --from D/sheet-0001.txt --count 4 -o D
[ "$sha_before" = "$(sha256sum D/sheet-0001.txt)" ] && echo "    D/sheet-0001.txt unchanged"
mkdir -p bindA bindB; cp sphere.txt bindA/s.txt; mount --bind bindA bindB
run "render bindA/s.txt -o bindB/s.txt (bind mount)" $W render bindA/s.txt -o bindB/s.txt
umount bindB
echo "== 4 faults"
mkdir -p full; mount -t tmpfs -o size=64k tmpfs full
$W render sphere.txt -o full/s.png -q; cp full/s.png $T/prev.png
dd if=/dev/zero of=full/filler bs=1k count=200 2>/dev/null
run "render (full disk)" $W render sphere.txt -o full/s.png --size 400 -q
cmp -s full/s.png $T/prev.png && echo "    previous full/s.png intact; temp files: $(ls -a full | grep -c tmp)"
run "demo (full disk)" $W demo -o full/demo --generations 0 --population 4 --grid 8 --no-interactive
run "atlas (full disk)" $W atlas --from torus --count 4 --size 32 --grid 12 -o full/atlas -q
run "validate (full disk)" $W validate sphere -o full/val --grid 20 --size 64
echo "    temp files left on the full disk: $(find full -name '*.tmp' -o -name '*.part-*' | wc -l)"
umount full
$PY -c "
open('many.txt','w').write('20 20 20\n30 100\n' + ''.join(f'1\n{k+1}\nxx*yy*+zz*+a{k+1}-\n' for k in range(3000)))"
$W parse many.txt | head -1 > /dev/null 2> $T/err.txt; echo "parse many.txt | head -1: rc=${PIPESTATUS[0]} | $(cat $T/err.txt)"
run "parse > /dev/full" bash -c "$W parse many.txt > /dev/full"
run "parse >&-" bash -c "$W parse many.txt >&-"
mkdir -p deep; $PY -c "open('deep/session.json','w').write('['*100000 + ']'*100000)"
run "lineage deep (session.json nested 100k)" $W lineage deep 1 -o l.png
mkdir -p acc; : > acc/accuracy.csv
run "accuracy --replot (empty CSV)" $W accuracy -o acc --replot
run "atlas --from steiner" $W atlas --from steiner --count 2 --size 32 --grid 12 -o st -q
echo "== 5 work"
run "atlas --count 10000000 --limit 1" $W atlas --from torus,heart --count 10000000 --limit 1 -o big -q
run "atlas --count 999999 --limit 1" $W atlas --from torus,heart --count 999999 --limit 1 -o big -q
run "atlas --count 999999 --limit 1 (resume)" $W atlas --from torus,heart --count 999999 --limit 1 -o big -q
run "atlas --count 10^12" $W atlas --from torus --count 1000000000000 -o big2 -q
run "select --population 40000" $W select --rank 7,3,12 --from many.txt -o sel.txt --population 40000 --seed 1 -q
echo "== 6 concurrency"
( $W demo -o D2 --generations 1 --population 4 --grid 8 --no-interactive > d2a.out 2> d2a.err; echo "demo A rc=$?" ) &
sleep 0.5
( $W demo -o D2 --generations 1 --population 4 --grid 8 --no-interactive > d2b.out 2> d2b.err; echo "demo B rc=$?" ) &
wait
tail -n 1 d2a.err d2b.err | sed 's/^/    /'
$W demo -o D3 --generations 3 --population 8 --grid 16 --no-interactive > /dev/null 2>&1 &
pid=$!; for i in $(seq 1 200); do [ -f D3/session/session.json ] && break; sleep 0.1; done; sleep 1; kill -KILL $pid; wait $pid; echo "interrupted demo rc=$?"
run "demo rerun into the interrupted directory" $W demo -o D3 --generations 0 --population 4 --grid 8 --no-interactive
echo "== 7 dask"
$PY -m http.server 18080 >/dev/null 2>&1 & hp=$!
$PY -c "
import socket
s=socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR,1); s.bind(('127.0.0.1',18081)); s.listen(5)
while True:
    c,_=s.accept(); c.sendall(b'HTTP/1.0 400 Bad\r\n\r\n' + b'\xff'*64)
" & gp=$!
sleep 1
run "--scheduler at an HTTP server" $W render sphere.txt -o s.png --scheduler tcp://127.0.0.1:18080
run "--scheduler at a server that sends bytes" $W render sphere.txt -o s.png --scheduler tcp://127.0.0.1:18081
run "--scheduler 'not a url'" $W render sphere.txt -o s.png --scheduler 'not a url'
run "--scheduler at a closed port" $W render sphere.txt -o s.png --scheduler tcp://127.0.0.1:18999
kill $hp $gp
