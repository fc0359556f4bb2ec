#!/usr/bin/env bash
# Regenerates docs/ao-montage.png: a 1M-atom slab at macro scale (several
# atoms a pixel) lit by a white environment and one key light, drawn four
# ways with ambient occlusion, each labelled with its time and its PSNR
# against the supersampled occluded ground truth:
#   direct 1 spp (--ao rays), the live NDF with --ao fast, the live NDF with
#   --ao rays (the reference's occlusion), and the 8×8-spp ground truth.
# Needs a release build (cargo build --release -p ndfi-cli) and ImageMagick.
# Usage: scripts/ao-figure.sh [OUT.png]   (default docs/ao-montage.png)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
ndfi=${NDFI:-$root/target/release/ndfi}
out=${1:-$root/docs/ao-montage.png}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
"$ndfi" gen slab --n 1000000 -o slab.mmpld 2> /dev/null
light=(--res 256 --view 30,35 --env white --env-intensity 0.8 --ambient 0)
# The seconds `ndfi render` reports (sampling + shading for --method ndf).
seconds() {
  sed -n -e 's/.*rendered in \([0-9.]*\) s.*/\1/p' \
    -e 's/.*sampled in \([0-9.]*\) s.*shaded in \([0-9.]*\) s.*/\1 \2/p' "$1" |
    awk '{ s = $1 + ($2 ? $2 : 0) } END { printf "%.2f", s }'
}
"$ndfi" render slab.mmpld -o truth.png --spp 8 --ao rays "${light[@]}" 2> truth.log
"$ndfi" render slab.mmpld -o direct.png --spp 1 --ao rays "${light[@]}" 2> direct.log
"$ndfi" render slab.mmpld -o fast.png --method ndf --ao fast "${light[@]}" 2> fast.log
"$ndfi" render slab.mmpld -o rays.png --method ndf --ao rays "${light[@]}" 2> rays.log
"$ndfi" render slab.mmpld -o plain.png --spp 8 "${light[@]}" 2> plain.log
psnr() {
  "$ndfi" compare "$1" truth.png --json |
    sed -n 's/.*"psnr_srgb":\([0-9.]*\).*/\1/p' | awk '{ printf "%.1f dB", $1 }'
}
precompute=$(sed -n 's/.*precomputed for .* in \([0-9.]*\) s.*/\1/p' fast.log)
label() { printf '%s\n%s s, %s' "$1" "$(seconds "$2.log")" "$3"; }
montage -font DejaVu-Sans -pointsize 13 -background white \
  -label "$(label 'no AO, 8×8 spp' plain "$(psnr plain.png)")" plain.png \
  -label "$(label 'direct 1 spp, AO rays' direct "$(psnr direct.png)")" direct.png \
  -label "$(label "NDF, AO fast (+${precompute} s once)" fast "$(psnr fast.png)")" fast.png \
  -label "$(label 'NDF 4×4, AO rays' rays "$(psnr rays.png)")" rays.png \
  -label "$(label 'ground truth 8×8, AO rays' truth 'reference')" truth.png \
  -tile 5x1 -geometry +4+4 "$out"
echo "wrote $out"
