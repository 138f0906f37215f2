#!/usr/bin/env bash
# Checks the module edges that includes alone can break: the server's adapter (server/app) and
# the simulated robot (client/robot, client/tools/agent) reach model/, env/ and skills/ only
# through agent/ (its model_api.h, env_api.h and skills_api.h), and the generic server
# (server/src, server/include) knows none of agent/, model/, env/ or skills/.
# Prints each offending line and exits 1 if there is one.
set -euo pipefail
cd "$(dirname "$0")/.."
bad=0
check() {  # check PATTERN DIR...
  local pattern=$1
  shift
  if grep -rnE "$pattern" --include='*.h' --include='*.cc' "$@"; then bad=1; fi
}
check '#include "vlmhrl/(model|env|skills)/|\b(model|env|skills)::' server/app client/robot client/tools/agent
check '#include "vlmhrl/(agent|model|env|skills)/|\b(agent|model|env|skills)::' server/src server/include
[ $bad -eq 0 ] && echo "layering: server/app and the robot use agent/ only; the generic server none of them"
exit $bad
