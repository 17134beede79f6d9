"""BipedPlant FMU: the 4-link biped of paper Sec. V (plant.components.BipedPlantComponent) behind FMI."""
from fmus.base import ComponentSlave
from plant.components import BipedPlantComponent


class BipedPlant(ComponentSlave):
    component_class = BipedPlantComponent
