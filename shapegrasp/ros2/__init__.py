"""ROS 2 without a bridge: rmw_zenoh's names, messages from a run, MCAP recordings, bag input."""
