<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim demand for arterial: arterial through traffic, side-street crossing and turning at J1-J3, trucks, buses, bikes.
     Flows use probability= (per second), so SUMO's seed varies the traffic. -->
<routes>
    <!-- vehicle types: SUMO Krauss with tau=1.5 (see docs: tau=1.0 inflates close-call rates) -->
    <vType id="car" vClass="passenger" tau="1.5" sigma="0.5"/>
    <vType id="truck" vClass="truck" tau="1.5" sigma="0.5"/>
    <vType id="bus" vClass="bus" tau="1.5" sigma="0.5"/>
    <vType id="bike" vClass="bicycle" tau="1.5" sigma="0.5"/>
    <flow id="car_WE" type="car" begin="0" end="3600" probability="0.220" from="AW_J1" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="car_EW" type="car" begin="0" end="3600" probability="0.220" from="AE_J3" to="J1_AW" departLane="best" departSpeed="max"/>
    <flow id="car_J1NS" type="car" begin="0" end="3600" probability="0.025" from="J1N_J1" to="J1_J1S" departLane="best" departSpeed="max"/>
    <flow id="car_J1SN" type="car" begin="0" end="3600" probability="0.025" from="J1S_J1" to="J1_J1N" departLane="best" departSpeed="max"/>
    <flow id="car_J1N_E" type="car" begin="0" end="3600" probability="0.020" from="J1N_J1" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="car_J1S_W" type="car" begin="0" end="3600" probability="0.020" from="J1S_J1" to="J1_AW" departLane="best" departSpeed="max"/>
    <flow id="car_W_J1N" type="car" begin="0" end="3600" probability="0.020" from="AW_J1" to="J1_J1N" departLane="best" departSpeed="max"/>
    <flow id="car_E_J1S" type="car" begin="0" end="3600" probability="0.020" from="AE_J3" to="J1_J1S" departLane="best" departSpeed="max"/>
    <flow id="car_W_J1S" type="car" begin="0" end="3600" probability="0.015" from="AW_J1" to="J1_J1S" departLane="best" departSpeed="max"/>
    <flow id="car_E_J1N" type="car" begin="0" end="3600" probability="0.015" from="AE_J3" to="J1_J1N" departLane="best" departSpeed="max"/>
    <flow id="car_J2NS" type="car" begin="0" end="3600" probability="0.025" from="J2N_J2" to="J2_J2S" departLane="best" departSpeed="max"/>
    <flow id="car_J2SN" type="car" begin="0" end="3600" probability="0.025" from="J2S_J2" to="J2_J2N" departLane="best" departSpeed="max"/>
    <flow id="car_J2N_E" type="car" begin="0" end="3600" probability="0.020" from="J2N_J2" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="car_J2S_W" type="car" begin="0" end="3600" probability="0.020" from="J2S_J2" to="J1_AW" departLane="best" departSpeed="max"/>
    <flow id="car_W_J2N" type="car" begin="0" end="3600" probability="0.020" from="AW_J1" to="J2_J2N" departLane="best" departSpeed="max"/>
    <flow id="car_E_J2S" type="car" begin="0" end="3600" probability="0.020" from="AE_J3" to="J2_J2S" departLane="best" departSpeed="max"/>
    <flow id="car_W_J2S" type="car" begin="0" end="3600" probability="0.015" from="AW_J1" to="J2_J2S" departLane="best" departSpeed="max"/>
    <flow id="car_E_J2N" type="car" begin="0" end="3600" probability="0.015" from="AE_J3" to="J2_J2N" departLane="best" departSpeed="max"/>
    <flow id="car_J3NS" type="car" begin="0" end="3600" probability="0.025" from="J3N_J3" to="J3_J3S" departLane="best" departSpeed="max"/>
    <flow id="car_J3SN" type="car" begin="0" end="3600" probability="0.025" from="J3S_J3" to="J3_J3N" departLane="best" departSpeed="max"/>
    <flow id="car_J3N_E" type="car" begin="0" end="3600" probability="0.020" from="J3N_J3" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="car_J3S_W" type="car" begin="0" end="3600" probability="0.020" from="J3S_J3" to="J1_AW" departLane="best" departSpeed="max"/>
    <flow id="car_W_J3N" type="car" begin="0" end="3600" probability="0.020" from="AW_J1" to="J3_J3N" departLane="best" departSpeed="max"/>
    <flow id="car_E_J3S" type="car" begin="0" end="3600" probability="0.020" from="AE_J3" to="J3_J3S" departLane="best" departSpeed="max"/>
    <flow id="car_W_J3S" type="car" begin="0" end="3600" probability="0.015" from="AW_J1" to="J3_J3S" departLane="best" departSpeed="max"/>
    <flow id="car_E_J3N" type="car" begin="0" end="3600" probability="0.015" from="AE_J3" to="J3_J3N" departLane="best" departSpeed="max"/>
    <flow id="truck_WE" type="truck" begin="0" end="3600" probability="0.020" from="AW_J1" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="truck_EW" type="truck" begin="0" end="3600" probability="0.020" from="AE_J3" to="J1_AW" departLane="best" departSpeed="max"/>
    <flow id="bus_WE" type="bus" begin="0" end="3600" probability="0.008" from="AW_J1" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="bus_EW" type="bus" begin="0" end="3600" probability="0.008" from="AE_J3" to="J1_AW" departLane="best" departSpeed="max"/>
    <flow id="bike_WE" type="bike" begin="0" end="3600" probability="0.010" from="AW_J1" to="J3_AE" departLane="best" departSpeed="max"/>
    <flow id="bike_J2SN" type="bike" begin="0" end="3600" probability="0.010" from="J2S_J2" to="J2_J2N" departLane="best" departSpeed="max"/>
</routes>
