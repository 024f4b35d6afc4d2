#!/usr/bin/env bash
# Run a command with DDS discovery confined to this machine and a private ROS domain,
# so nothing we start here sends a packet beyond loopback or meets another run's nodes.
# Keeps a ROS_DOMAIN_ID the caller set; otherwise picks one from the process id.
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( ($$ % 90) + 10 ))}
exec "$@"
