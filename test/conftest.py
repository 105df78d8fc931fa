"""Test-session setup: an isolated DDS domain for this pytest run."""
import os

# Every pytest run talks on its own domain, so parallel runs (and a user's
# other nodes) never see each other's topics.
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
