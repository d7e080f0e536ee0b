#!/usr/bin/env bash
# The wheel smoke test (issue 11, item 4): build the wheel, install it into a fresh venv outside the checkout and run
# what a user would run first (the wheel's ahead-of-time ticks must load, compiling nothing).
# Usage: bash .ci/wheel_smoke.sh [PYTHON]   (default python3; PYTHON needs `build`
# or falls back to `pip wheel`). Prints each step with its wall time; exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${1:-python3}
checkout=$(pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/mic-pin-wheel.XXXXXX")
trap 'rm -rf "$work"' EXIT

step() {  # step LABEL COMMAND...: run, print its wall time
  local label=$1; shift
  local t0=$SECONDS
  echo "== $label"
  "$@"
  echo "   ($label: $((SECONDS - t0)) s)"
}

build_wheel() {
  if "$PYTHON" -c "import build" 2>/dev/null; then
    "$PYTHON" -m build --wheel --outdir "$work/dist" . >"$work/build.log" 2>&1 || { tail -n 30 "$work/build.log"; return 1; }
  else
    "$PYTHON" -m pip wheel --no-deps -w "$work/dist" . >"$work/build.log" 2>&1 || { tail -n 30 "$work/build.log"; return 1; }
  fi
  rm -rf build  # setuptools' staging folder in the checkout
  ls "$work/dist"
}

step "build the wheel" build_wheel
wheel=$(ls "$work"/dist/mic_pin-*.whl)
step "fresh venv" "$PYTHON" -m venv "$work/venv"
step "pip install the wheel" "$work/venv/bin/python" -m pip install -q "$wheel"

cd "$work"  # outside the checkout: nothing can be imported from it
unset PYTHONPATH MIC_PIN_URDF_DIR
py="$work/venv/bin/python"
step "import from the wheel" "$py" -c "
import mic_pin, pathlib, sys
f = pathlib.Path(mic_pin.__file__).resolve()
print('mic_pin', mic_pin.__version__, 'from', f.parent)
sys.exit(0 if not str(f).startswith('$checkout/') else 'mic_pin imported from the checkout, not the wheel')
"
step "the wheel's ahead-of-time ticks" "$py" -c "
from controllers import aot
from mic_pin.scenarios import two_panda_wall_task
fns = aot.tick_functions()
print('  ticks:', fns.build, fns.reason or '', 'from', fns.mic_tick)
assert fns.build == 'aot', fns.reason
task = two_panda_wall_task()
for kind in ('mic', 'oic', 'impedance'):
    ctl = task.make_controller(kind)
    print(f'  {kind:<10} {ctl.backend} {ctl.kernel_build}  first tick {ctl.warm_up():.3f} s')
    assert ctl.kernel_build == 'aot', ctl.kernel_build_reason
"
step "load_robot for every shipped robot" "$py" -c "
import importlib.util
from mic_pin.core.robots import ROBOTS, load_robot
for name, spec in ROBOTS.items():
    if spec.source == 'pybullet_data' and importlib.util.find_spec('pybullet_data') is None:
        print(f'  {name:<14} (its URDF needs the iiwa extra, not installed here)')
        continue
    r = load_robot(name)
    print(f'  {name:<14} nv {r.nv}  ee {r.ee_frame:<16} {r.urdf_path}')
"
step "mic-pin paper example2 --fast" "$work/venv/bin/mic-pin" paper example2 --fast --no-progress --out "$work/example2"
step "mic-pin demo --fast" "$work/venv/bin/mic-pin" demo --fast --no-progress --out "$work/demo"
step "mic-pin bench arm" "$work/venv/bin/mic-pin" bench arm
for f in example2/metrics.json example2/replay.html example2/fig8.png demo/metrics.json demo/replay.html; do
  test -s "$work/$f" || { echo "missing output: $f"; exit 1; }
done
echo "wheel smoke test passed"
