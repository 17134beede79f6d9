"""BipedController FMU: the biped controller of paper Sec. VI (controller.components.BipedControllerComponent) behind FMI."""
from fmus.base import ComponentSlave
from controller.components import BipedControllerComponent


class BipedController(ComponentSlave):
    component_class = BipedControllerComponent
