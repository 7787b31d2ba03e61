# shellcheck shell=bash
# Creates or refreshes one of the project's virtualenvs, .venv in the repo root by default.
# Sourced, not run:
#     source scripts/_venv.sh "rl,dev,docs"    # the extras to install; "" for the runtime deps only
#     source scripts/_venv.sh "rl,dev,ray" .venv-ray constraints-ray.txt  # the Ray venv
# The second and third arguments name the venv folder and the constraints file (default .venv
# and constraints.txt): the ray extra's ray[rllib] pins a gymnasium other than constraints.txt's,
# so it lives in a venv of its own with its own pins.
# After it, the shell's cwd is the repo root and REPO_ROOT, VENV, CONSTRAINTS and CALLER_DIR
# are set.
#
# The install (`pip install -c CONSTRAINTS -e ".[EXTRAS]"`) is skipped while a stamp in the
# venv shows that pyproject.toml and CONSTRAINTS are unchanged since the last successful
# install and that it covered the extras asked for. `rm -rf .venv` starts from scratch.
# CROPNAV_PYTHON picks the interpreter (default: python3.11, else python3 when it is 3.11+).

set -euo pipefail

CALLER_DIR=$PWD
REPO_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=$REPO_ROOT/${2:-.venv}
CONSTRAINTS=${3:-constraints.txt}
cd "$REPO_ROOT"

_venv_log() { printf '[venv] %s\n' "$*" >&2; }
_venv_die() { printf '[venv] error: %s\n' "$*" >&2; exit 1; }

# True when interpreter $1 runs and is Python 3.11 or newer.
_venv_is_311() { "$1" -c 'import sys; sys.exit(sys.version_info < (3, 11))' >/dev/null 2>&1; }

_venv_python() {
    if [[ -n ${CROPNAV_PYTHON:-} ]]; then
        _venv_is_311 "$CROPNAV_PYTHON" || _venv_die "CROPNAV_PYTHON=$CROPNAV_PYTHON is not a Python 3.11+"
        printf '%s\n' "$CROPNAV_PYTHON"
        return
    fi
    local candidate
    # `command -v` alone is not enough: a pyenv shim exists even when its version is absent.
    for candidate in python3.11 python3; do
        if command -v "$candidate" >/dev/null 2>&1 && _venv_is_311 "$candidate"; then
            printf '%s\n' "$candidate"
            return
        fi
    done
    _venv_die "cropnav-gym needs Python 3.11 or newer: neither python3.11 nor python3 is one" \
        "(found python3: $(python3 --version 2>&1 || echo none)); install it or set CROPNAV_PYTHON"
}

_venv_create() {
    local python
    python=$(_venv_python)
    _venv_log "creating ${VENV#"$REPO_ROOT/"} with $python ($("$python" --version 2>&1))"
    rm -rf "$VENV"
    if ! "$python" -m venv "$VENV"; then
        rm -rf "$VENV"
        _venv_die "'$python -m venv ${VENV#"$REPO_ROOT/"}' failed (on Debian/Ubuntu: apt-get install python3.11-venv)"
    fi
}

# The extras "a,b" as sorted, unique lines.
_venv_extras_lines() { tr ',' '\n' <<<"$1" | sed 's/[[:space:]]//g; /^$/d' | sort -u; }

_venv_install() {
    local requested=$1 stamp=$VENV/.cropnav-install digest installed="" wanted missing
    [[ -f pyproject.toml && -f $CONSTRAINTS ]] || _venv_die "pyproject.toml or $CONSTRAINTS missing in $REPO_ROOT"
    digest=$(CONSTRAINTS=$CONSTRAINTS "$VENV/bin/python" - <<'PY'
import hashlib
import os
digest = hashlib.sha256()
for name in ("pyproject.toml", os.environ["CONSTRAINTS"]):
    with open(name, "rb") as handle:
        digest.update(name.encode() + b"\0" + handle.read() + b"\0")
print(digest.hexdigest())
PY
)
    if [[ -f $stamp && $(sed -n 1p "$stamp") == "$digest" ]]; then
        installed=$(sed -n 2p "$stamp")
        missing=$(comm -23 <(_venv_extras_lines "$requested") <(_venv_extras_lines "$installed"))
        if [[ -z $missing ]]; then
            return 0
        fi
        # Same pins, more extras: install the union so the stamp stays true for both.
        requested="$installed,$requested"
    fi
    wanted=$(_venv_extras_lines "$requested" | paste -sd, -)
    local started=$SECONDS
    # -qq: pip's errors only (warnings from this machine's index settings would drown them).
    _venv_log "installing cropnav-gym${wanted:+[$wanted]} into ${VENV#"$REPO_ROOT/"} (pinned by $CONSTRAINTS)"
    "$VENV/bin/python" -m pip install -qq --disable-pip-version-check \
        -c "$CONSTRAINTS" --upgrade pip
    "$VENV/bin/python" -m pip install -qq --disable-pip-version-check \
        -c "$CONSTRAINTS" -e ".${wanted:+[$wanted]}"
    printf '%s\n%s\n' "$digest" "$wanted" >"$stamp.tmp"
    mv "$stamp.tmp" "$stamp"
    _venv_log "installed in $((SECONDS - started)) s"
}

if ! { [[ -x $VENV/bin/python ]] && _venv_is_311 "$VENV/bin/python"; }; then
    _venv_create
fi
_venv_install "${1-}"
