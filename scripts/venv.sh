# Sourced by the scripts in this folder: create ./.venv if needed, activate it and install
# lfd_ros (editable) with the extras in $LFD_EXTRAS (e.g. "[test]").
PY=${PYTHON:-python3}
[ -f .venv/bin/activate ] && [ -x .venv/bin/python ] || "$PY" -m venv --clear .venv   # (again if an earlier run was cut short)
# shellcheck disable=SC1091
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q -e ".${LFD_EXTRAS:-}"
