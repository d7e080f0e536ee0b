"""mic-pin: Multiple Impedance Control for n robot arms holding one object, on Pinocchio.

The top-level import is light: subpackages (``mic_pin.sim``, ``mic_pin.viz``, ``mic_pin.linear``) are imported
on demand.
"""

from mic_pin import exceptions
from mic_pin.exceptions import MicPinError

__version__ = "0.2.0.dev0"

__all__ = ["MicPinError", "__version__", "exceptions"]
