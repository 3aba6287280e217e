# As the thesis's validation (§9.2): high costs for service ways (driveways to car parks and
# buildings, where cars come out), so the route avoids them even at the price of a detour.
name: service_averse
description: Avoids service ways (driveways, car park aisles) where cars come and go.
highway:
  service: 20.0
hazard: 3.0
