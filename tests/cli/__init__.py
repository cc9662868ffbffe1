"""Tests of the ``ddc`` command as a user meets it: terminals, signals, addresses, errors."""
