"""Test-session setup: an isolated DDS domain for this pytest run."""
import os

# Every pytest run talks on its own domain, so parallel runs (and a user's
# other nodes) never see each other's topics.
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

# Property tests: the same examples on every run (a red CI run must be
# reproducible, and a green one must not depend on the draw); set
# SMA_HYPOTHESIS_PROFILE=explore to draw new examples while developing.
from hypothesis import settings  # noqa: E402

settings.register_profile('repeatable', derandomize=True, print_blob=True)
settings.register_profile('explore', derandomize=False, print_blob=True)
settings.load_profile(os.environ.get('SMA_HYPOTHESIS_PROFILE', 'repeatable'))
