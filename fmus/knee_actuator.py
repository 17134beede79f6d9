"""KneeActuator FMU: the knee actuators, ideal (Sec. III) or vsaUT-II (Sec. V) (plant.components.KneeActuatorComponent) behind FMI."""
from fmus.base import ComponentSlave
from plant.components import KneeActuatorComponent


class KneeActuator(ComponentSlave):
    component_class = KneeActuatorComponent
