#!/usr/bin/env bash
# Builds pinocchio's side of the comparison (pinocchio_bench.cpp against pinocchio's shipped wheel)
# into $root/target/pinocchio_bench, installing what it needs on the first run: sourced by run.sh
# and instructions.sh after they set `here`, `root` and `venv`; sets `bin` and defines `apt_install`.
# Debian packages, through sudo when not root.
apt_install() {
    local sudo_cmd=""
    [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
    $sudo_cmd apt-get install -y -q "$@" >/dev/null
}
dpkg -s liburdfdom-headers-dev >/dev/null 2>&1 || apt_install liburdfdom-headers-dev g++
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q "pin==4.1.0" cmeel-eigen
prefix="$("$venv/bin/python" -c 'import cmeel, os; print(os.path.join(os.path.dirname(cmeel.__file__), "..", "cmeel.prefix"))' 2>/dev/null || true)"
[ -d "$prefix/include/pinocchio" ] || prefix="$(ls -d "$venv"/lib/python3*/site-packages/cmeel.prefix)"

# The definitions of pinocchio's CMake config (pinocchioTargets.cmake); no -march=native (it breaks
# Eigen's ABI against the shipped library).
bin="$root/target/pinocchio_bench"
mkdir -p "$root/target"
g++ -std=c++17 -O3 -DNDEBUG \
    -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS \
    -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION -DPINOCCHIO_WITH_URDFDOM \
    -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3 -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 \
    -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0 \
    -I"$prefix/include" -I"$prefix/include/eigen3" "$here/pinocchio_bench.cpp" -o "$bin" \
    -L"$prefix/lib" -Wl,-rpath,"$prefix/lib" -lpinocchio_default -lpinocchio_parsers -lurdfdom_model

