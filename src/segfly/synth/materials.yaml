# Appearance of the synthetic world, per taxonomy class name.
# albedo: sRGB base colour; texture: strength of the world-anchored texture (0 = flat colour);
# temperature_c: surface temperature in the thermal band (before sun heating and texture).
road:            {albedo: [78, 78, 82],    texture: 0.25, temperature_c: 38}
walkway:         {albedo: [172, 162, 148], texture: 0.30, temperature_c: 33}
dirt:            {albedo: [124, 96, 66],   texture: 0.45, temperature_c: 30}
gravel:          {albedo: [150, 148, 140], texture: 0.55, temperature_c: 32}
rock:            {albedo: [118, 112, 106], texture: 0.45, temperature_c: 31}
grass:           {albedo: [84, 128, 52],   texture: 0.40, temperature_c: 24}
vegetation:      {albedo: [58, 96, 38],    texture: 0.50, temperature_c: 22}
tree:            {albedo: [42, 82, 32],    texture: 0.55, temperature_c: 20}
ground_obstacle: {albedo: [196, 118, 44],  texture: 0.20, temperature_c: 34}
person:          {albedo: [170, 60, 60],   texture: 0.10, temperature_c: 34}
bicycle:         {albedo: [40, 60, 170],   texture: 0.10, temperature_c: 29}
vehicle:         {albedo: [120, 120, 130], texture: 0.10, temperature_c: 36}
water:           {albedo: [44, 72, 104],   texture: 0.12, temperature_c: 14}
building:        {albedo: [188, 178, 160], texture: 0.30, temperature_c: 28}
roof:            {albedo: [150, 66, 52],   texture: 0.30, temperature_c: 42}
cable:           {albedo: [30, 30, 30],    texture: 0.0,  temperature_c: 30}
cable_tower:     {albedo: [110, 112, 120], texture: 0.15, temperature_c: 32}
parking_lot:     {albedo: [96, 96, 100],   texture: 0.25, temperature_c: 37}
construction:    {albedo: [164, 134, 96],  texture: 0.45, temperature_c: 34}
crane:           {albedo: [226, 186, 36],  texture: 0.10, temperature_c: 32}
truck:           {albedo: [205, 205, 212], texture: 0.10, temperature_c: 36}
