# Sourced by the scripts: the project's virtual environment with the package installed
# (editable, so that a rebuild picks up Rust changes). Sets $py.
venv=${SKILLPLAN_VENV:-.venv}
if [ ! -x "$venv/bin/python" ]; then
  "${PYTHON:-python3}" -m venv "$venv"
fi
py="$venv/bin/python"
"$py" -m pip install --quiet --disable-pip-version-check -e ".[${SKILLPLAN_EXTRAS:-test}]"
