"""Semantic ids of the label image drawn alongside every frame, and the colours to look at one in."""
import numpy as np

SKY, GROUND, ROAD, SIDEWALK, MARKING, CROSSING, PARKING, BUS_STOP, KERB = 0, 1, 2, 3, 4, 5, 6, 7, 8
CAR, VAN, BUS, BIKE, EGO, PEDESTRIAN, RIDER = 10, 11, 12, 13, 14, 15, 16
FOOD_STALL, GAS_STATION, CAFE, SHELTER, TRAFFIC_LIGHT, POI_OTHER = 20, 21, 22, 23, 24, 25
BUILDING, TREE, POLE = 26, 27, 28
NAMES = {SKY: "sky", GROUND: "ground", ROAD: "road", SIDEWALK: "sidewalk", MARKING: "lane_marking",
         CROSSING: "crossing", PARKING: "parking_bay", BUS_STOP: "bus_stop_area", KERB: "kerb",
         CAR: "car", VAN: "van", BUS: "bus", BIKE: "bike", EGO: "ego", PEDESTRIAN: "pedestrian", RIDER: "rider",
         FOOD_STALL: "food_stall", GAS_STATION: "gas_station", CAFE: "cafe", SHELTER: "bus_shelter",
         TRAFFIC_LIGHT: "traffic_light", POI_OTHER: "poi", BUILDING: "building", TREE: "tree", POLE: "lamp_post"}
VEHICLE_LABEL = {"car": CAR, "van": VAN, "bus": BUS, "bike": BIKE, "pedestrian": PEDESTRIAN}
POI_LABEL = {"food_stall": FOOD_STALL, "gas_station": GAS_STATION, "cafe": CAFE}

# colours (RGB) for looking at a label image (`colourise`); an id without one is magenta
PALETTE = {SKY: (70, 130, 180), GROUND: (107, 142, 35), ROAD: (128, 64, 128), SIDEWALK: (244, 35, 232),
           MARKING: (255, 255, 255), CROSSING: (200, 200, 120), PARKING: (250, 170, 160), BUS_STOP: (230, 150, 140),
           KERB: (152, 251, 152), CAR: (0, 0, 142), VAN: (0, 60, 100), BUS: (0, 80, 100), BIKE: (119, 11, 32),
           EGO: (20, 20, 20), PEDESTRIAN: (220, 20, 60), RIDER: (255, 0, 0), FOOD_STALL: (250, 120, 30),
           GAS_STATION: (190, 153, 153), CAFE: (180, 100, 60), SHELTER: (150, 100, 100),
           TRAFFIC_LIGHT: (250, 170, 30), POI_OTHER: (160, 160, 160), BUILDING: (70, 70, 70),
           TREE: (60, 180, 60), POLE: (153, 153, 153)}


def colourise(labels):
    """A label image (H, W) of ids as an RGB picture (H, W, 3) in `PALETTE`'s colours."""
    lut = np.tile(np.array([255, 0, 255], np.uint8), (256, 1))
    for label, rgb in PALETTE.items():
        lut[label] = rgb
    return lut[np.asarray(labels, np.uint8)]
