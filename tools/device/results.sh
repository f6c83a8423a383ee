# Sourced first by every lent-GPU call: the call may bring back at most 8 files, and a run cut
# short must keep what it had, so results go to $R and, before every command, into one tar under
# $OUT (results.tar, with the whole log as log.txt); each command is echoed as it starts.
R=/tmp/res
rm -rf "$R" && mkdir -p "$R"
exec > >(tee -a "$R/log.txt") 2>&1
_keep() {
  case "$BASH_COMMAND" in _keep*|tar\ *) return ;; esac
  tar -cf "$OUT/results.tar" -C "$R" . 2>/dev/null
  echo "+ $BASH_COMMAND"
}
trap _keep DEBUG
trap 'tar -cf "$OUT/results.tar" -C "$R" . 2>/dev/null' EXIT
