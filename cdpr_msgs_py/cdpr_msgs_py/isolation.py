"""Give a process (test run, cell run) its own ROS domain with discovery kept on localhost."""

from collections.abc import MutableMapping
import os
import time

#: Set to '1' by a caller whose ROS_DOMAIN_ID must be kept (e.g. a test that talks to the
#: processes it starts).
KEEP_DOMAIN_ID_VARIABLE = 'CDPR_KEEP_DOMAIN_ID'
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 100


def isolate_ros_environment(env: MutableMapping) -> int:
    """Set ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE in ``env``; return the domain id.

    The domain id already in ``env`` is kept when ``CDPR_KEEP_DOMAIN_ID=1``; otherwise a
    free-looking id in 1..100 is derived from the pid and the wall time. The discovery range is
    set to LOCALHOST unless the caller set one.
    """
    if env.get(KEEP_DOMAIN_ID_VARIABLE) == '1' and 'ROS_DOMAIN_ID' in env:
        text = env['ROS_DOMAIN_ID']
        try:
            domain_id = int(text)
        except ValueError:
            raise ValueError(
                f'ROS_DOMAIN_ID: expected an integer, got {text!r}') from None
        if not 0 <= domain_id <= 232:
            raise ValueError(f'ROS_DOMAIN_ID: expected 0..232, got {domain_id}')
    else:
        span = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1
        domain_id = DOMAIN_ID_MIN + (os.getpid() * 7919 + time.time_ns() // 1000) % span
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain_id
