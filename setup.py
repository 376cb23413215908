"""Only what pyproject.toml cannot say: the cffi C extension, with a clear message when it
cannot be compiled."""

from setuptools import setup
from setuptools.command.build_ext import build_ext


class BuildExtWithHint(build_ext):
    def run(self):
        try:
            super().run()
        except Exception as error:  # distutils' CompileError / PlatformError vary by version
            raise SystemExit(
                "neurohand: building the C extensions failed (%s).\n"
                "They need a C compiler and the Python headers; if either is missing, on\n"
                "Debian/Ubuntu run\n"
                "  sudo apt-get install build-essential python3-dev\n"
                "then install again." % error
            ) from error


setup(
    cffi_modules=[
        "host/link/fastdecode_build.py:ffibuilder",
        "host/encoders/receptors_build.py:ffibuilder",
        "host/snn/cuba_build.py:ffibuilder",
    ],
    cmdclass={"build_ext": BuildExtWithHint},
)
