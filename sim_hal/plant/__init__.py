"""Plant models behind the simulated hardware: small, documented, parameters in ``[plant.*]``.

Each model keeps its own "true" parameters, apart from the firmware's nominal ones,
so that identification has something to find.
"""
from sim_hal.plant.tail import ImuMeasurement, ImuPlantConfig, TailPlant, TailPlantConfig, TailState

__all__ = ["ImuMeasurement", "ImuPlantConfig", "TailPlant", "TailPlantConfig", "TailState"]
