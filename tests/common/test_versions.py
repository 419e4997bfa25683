"""The recorded library versions are the installed ones, read from package metadata."""

import platform

import cv2
import numpy as np
import sklearn

from common.versions import VERSIONED, library_versions, with_versions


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


def test_an_output_gets_the_versions_beside_its_data_and_keeps_the_data():
    data = {"V": 0.5}
    out = with_versions(data, "no-such-distribution")
    assert data == {"V": 0.5}  # not changed in place
    assert out == {"V": 0.5, "versions": library_versions((*VERSIONED, "no-such-distribution"))}
    assert list(out["versions"])[-1] == "no-such-distribution"
