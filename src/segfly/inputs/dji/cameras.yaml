# The DJI cameras segfly knows (segfly.inputs.dji.cameras), from DJI's published specifications: by the Model in a
# photo's EXIF, then by which camera of the drone took it (rgb: the wide or only visual camera; thermal).
#   sensor_mm: the active sensor's width and height (mm); pixels: its full-resolution image (the sensor's aspect):
#     an image of another aspect is a crop of the sensor (16:9 of a 4:3 sensor keeps its width), one of the
#     same aspect the whole sensor (a 48 MP sensor's 12 MP images too);
#   pixel_um: instead, the size of an image pixel on the sensor, for cameras whose images are their sensor's
#     pixels uncropped (thermal cores of either size);
#   focal_mm: the fixed lens's focal length (left out for interchangeable lenses: EXIF FocalLength is used). Extend or correct
# this table from the config (ingest.cameras) or with `segfly ingest-dji --cameras FILE`, in the same form.
FC300S: {rgb: {name: Phantom 3 Advanced/Professional, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 3.61}}
FC300X: {rgb: {name: Phantom 3 Professional, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 3.61}}
FC300C: {rgb: {name: Phantom 3 Standard, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 3.61}}
FC330: {rgb: {name: Phantom 4, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 3.61}}
FC6310: {rgb: {name: Phantom 4 Pro/Advanced, sensor_mm: [13.2, 8.8], pixels: [5472, 3648], focal_mm: 8.8}}
FC6310S: {rgb: {name: Phantom 4 Pro V2.0, sensor_mm: [13.2, 8.8], pixels: [5472, 3648], focal_mm: 8.8}}
FC6310R: {rgb: {name: Phantom 4 RTK, sensor_mm: [13.2, 8.8], pixels: [5472, 3648], focal_mm: 8.8}}
FC6510: {rgb: {name: Zenmuse X4S, sensor_mm: [13.2, 8.8], pixels: [5472, 3648], focal_mm: 8.8}}
FC6520: {rgb: {name: Zenmuse X5S, sensor_mm: [17.3, 13.0], pixels: [5280, 3956]}}
FC220: {rgb: {name: Mavic Pro, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 4.73}}
FC7203: {rgb: {name: Mavic Mini, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 4.49}}
FC7303: {rgb: {name: Mini 2, sensor_mm: [6.17, 4.55], pixels: [4000, 3000], focal_mm: 4.49}}
FC3582: {rgb: {name: Mini 3 Pro, sensor_mm: [9.7, 7.3], pixels: [8064, 6048], focal_mm: 6.72}}
FC8482: {rgb: {name: Mini 4 Pro, sensor_mm: [9.7, 7.3], pixels: [8064, 6048], focal_mm: 6.72}}
FC3170: {rgb: {name: Mavic Air 2, sensor_mm: [6.4, 4.8], pixels: [8000, 6000], focal_mm: 4.49}}
FC3411: {rgb: {name: Air 2S, sensor_mm: [13.2, 8.8], pixels: [5472, 3648], focal_mm: 8.38}}
L1D-20c: {rgb: {name: Mavic 2 Pro (Hasselblad), sensor_mm: [13.2, 8.8], pixels: [5472, 3648], focal_mm: 10.26}}
L2D-20c: {rgb: {name: Mavic 3 (Hasselblad), sensor_mm: [17.3, 13.0], pixels: [5280, 3956], focal_mm: 12.29}}
M3E: {rgb: {name: Mavic 3 Enterprise, sensor_mm: [17.3, 13.0], pixels: [5280, 3956], focal_mm: 12.29}}
M3M: {rgb: {name: Mavic 3 Multispectral, sensor_mm: [17.3, 13.0], pixels: [5280, 3956], focal_mm: 12.29}}
M3T:
  rgb: {name: Mavic 3 Thermal wide, sensor_mm: [6.4, 4.8], pixels: [8000, 6000], focal_mm: 4.4}
  thermal: {name: Mavic 3 Thermal infrared, pixel_um: 12, focal_mm: 9.1}
M30T:
  rgb: {name: Matrice 30T wide, sensor_mm: [6.4, 4.8], pixels: [8000, 6000], focal_mm: 4.5}
  thermal: {name: Matrice 30T infrared, pixel_um: 12, focal_mm: 9.1}
ZH20T:
  rgb: {name: Zenmuse H20T wide, sensor_mm: [6.29, 4.71], pixels: [4056, 3040], focal_mm: 4.5}
  thermal: {name: Zenmuse H20T infrared, pixel_um: 12, focal_mm: 13.5}
MAVIC2-ENTERPRISE-ADVANCED:
  rgb: {name: Mavic 2 Enterprise Advanced visual, sensor_mm: [6.4, 4.8], pixels: [8000, 6000], focal_mm: 4.5}
  thermal: {name: Mavic 2 Enterprise Advanced infrared, pixel_um: 12, focal_mm: 9.0}
XT2: {thermal: {name: Zenmuse XT2 infrared (640 or 336 px core; lens by EXIF), pixel_um: 17}}
ZenmuseP1: {rgb: {name: Zenmuse P1 (lens by EXIF), sensor_mm: [35.9, 24.0], pixels: [8192, 5460]}}
