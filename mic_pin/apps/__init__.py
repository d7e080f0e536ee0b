"""Applications on the public API: the ``mic-pin`` command, the demo, the friction demo, the paper's reproductions.

Nothing in the library imports this package (``make lint`` checks it); each module here is what a user could
have written on top of :mod:`mic_pin.scenarios`, :mod:`controllers`, :mod:`mic_pin.sim` and :mod:`mic_pin.viz`.
"""

__all__: list[str] = []
