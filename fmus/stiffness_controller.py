"""StiffnessController FMU: the S-SLIP knee-stiffness controller of paper Sec. III-IV (controller.components.StiffnessControllerComponent) behind FMI."""
from fmus.base import ComponentSlave
from controller.components import StiffnessControllerComponent


class StiffnessController(ComponentSlave):
    component_class = StiffnessControllerComponent
