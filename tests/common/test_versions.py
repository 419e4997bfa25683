"""The recorded library versions are the installed ones, read from package metadata."""

import platform

import cv2
import numpy as np
import sklearn

from common.versions import VERSIONED, library_versions


def test_the_recorded_versions_are_the_installed_ones():
    versions = library_versions()
    assert list(versions) == ["python", *VERSIONED]
    assert versions["python"] == platform.python_version()
    # opencv's metadata carries the wheel's build number past cv2.__version__
    assert versions["opencv-python-headless"].startswith(cv2.__version__ + ".")
    assert versions["scikit-learn"] == sklearn.__version__
    assert versions["numpy"] == np.__version__
    assert "not installed" not in versions.values()


def test_a_missing_distribution_is_named_not_installed():
    versions = library_versions(("numpy", "no-such-distribution"))
    assert versions == {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "no-such-distribution": "not installed",
    }
