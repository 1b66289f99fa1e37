"""Keys of the bus benchmark (through the key scheme)."""
from contracts import keys

PING = keys.stream("bench", "ping")
PONG = keys.stream("bench", "pong")
FLOOD = keys.stream("bench", "flood")
DONE = keys.stream("bench", "done")
RECORD = keys.stream("bench", "rec")
