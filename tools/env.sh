# Source me: activates the virtual environment and the colcon install.
#   source tools/env.sh
_sma_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_sma_venv="${SMA_VENV:-$_sma_repo/.venv}"
# shellcheck disable=SC1091
source "$_sma_venv/bin/activate"
export AMENT_PREFIX_PATH="$_sma_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# colcon's setup.bash refers to unset variables; relax nounset around it.
case $- in *u*) _sma_u=1; set +u;; *) _sma_u=0;; esac
# shellcheck disable=SC1091
source "$_sma_repo/install/setup.bash"
[ "$_sma_u" = 1 ] && set -u
unset _sma_repo _sma_venv _sma_u
