"""What MicroPython provides built in and CPython does not, for the shared source.

`@micropython.native` and `@micropython.viper` ask MicroPython's compiler for machine code (it
reads the decorators by name, at compile time); under CPython they leave the function as it
is. In viper code, ptr8/ptr16/ptr32(buf) are compiled in as raw pointers into a buffer,
whatever the module binds to those names; under CPython the buffer is indexed itself. Viper
loads are unsigned (ptr32 does not sign-extend on a 64-bit port), so the shared source puts
only non-negative values behind them.
"""

try:
    import micropython
except ImportError:  # CPython

    class micropython:  # noqa: N801 - stands in for the module of that name
        @staticmethod
        def native(function):
            return function

        @staticmethod
        def viper(function):
            return function

        @staticmethod
        def const(value):
            return value


def _buffer(buf):
    return buf


ptr8 = ptr16 = ptr32 = _buffer


def install():
    """Make `import micropython` work under CPython too (the host runs firmware modules, the
    HIL the whole firmware): the stand-in above, one definition for all of them. Returns
    the module that `import micropython` now gives."""
    import sys

    return sys.modules.setdefault("micropython", micropython)
