#!/usr/bin/env bash
# Regenerates src/render/font/DejaVuSans-subset.ttf, the one font every PNG ovexp writes uses
# (plot labels, render titles and legends). It is DejaVu Sans 2.37 (Debian's fonts-dejavu-core)
# cut to Latin-1 and the few symbols our captions use, without hinting: ~35 KB instead of 760 KB.
# Licence: src/render/font/LICENSE (Bitstream Vera licence; DejaVu changes are public domain).
# Needs fonttools (pip install fonttools); not run by CI.
set -euo pipefail
src=${1:-/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf}
out=$(dirname "$0")/../src/render/font/DejaVuSans-subset.ttf
pyftsubset "$src" \
  --unicodes="U+0020-007E,U+00A0-00FF,U+0394,U+03B1-03C9,U+2013,U+2014,U+2018-201D,U+2026,U+2192,U+2212,U+2248,U+2264,U+2265,U+221E" \
  --no-hinting --layout-features='kern' --name-IDs='*' --output-file="$out"
ls -l "$out"
