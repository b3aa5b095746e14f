"""segfly: aerial RGB and RGB-thermal semantic-segmentation datasets by the 2D-3D-2D paradigm."""

__version__ = "0.1.0"
