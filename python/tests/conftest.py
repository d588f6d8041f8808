"""The fakes (python/fakes) stand in for stretch_body and the camera in every test."""

import os
import sys

FAKES = os.path.join(os.path.dirname(__file__), "..", "fakes")
sys.path.insert(0, os.path.abspath(FAKES))
URDF = os.path.abspath(os.path.join(
    os.path.dirname(__file__), "..", "..", "assets", "stretch_urdf",
    "stretch_description_RE2V0_eoa_wrist_dw3_tool_sg3.urdf"))
