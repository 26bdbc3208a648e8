"""Semantic ids of the label image drawn alongside every frame."""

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
