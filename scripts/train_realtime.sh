#!/usr/bin/env bash
# The `realtime` configuration on a CPU budget (1600 single + 250 dual steps, about 1.6 hours here):
# scripts/train_cpu_budget.sh with CONFIG=realtime (see there). Resumable.
set -euo pipefail
CONFIG=realtime exec "$(dirname "$0")/train_cpu_budget.sh" "$@"
