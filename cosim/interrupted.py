"""A Ctrl-C that says what the interrupted command keeps (the CLI prints it as its one line)."""
from __future__ import annotations


class Interrupted(KeyboardInterrupt):
    """Raised from a KeyboardInterrupt by a command that has something to say about it. Any other
    KeyboardInterrupt's text is not shown: Python may have rewrapped it on the way (a codec's
    "decoding with 'cp437' codec failed (KeyboardInterrupt: )" when it hit zipfile's name decoding)."""
