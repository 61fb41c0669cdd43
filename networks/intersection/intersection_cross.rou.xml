<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim CROSS-ONLY demand for intersection (only the E/W flows of intersection.rou.xml): an ego from N or S
     arrives first at its line, so a red-light runner meets crossing traffic. Original note: all 12 turning relations, trucks, buses, bikes and pedestrians (personFlow).
     Flows use probability= (per second), so SUMO's seed varies the traffic. -->
<routes>
    <!-- vehicle types: SUMO Krauss with tau=1.5 (see docs: tau=1.0 inflates close-call rates) -->
    <vType id="car" vClass="passenger" tau="1.5" sigma="0.5"/>
    <vType id="truck" vClass="truck" tau="1.5" sigma="0.5"/>
    <vType id="bus" vClass="bus" tau="1.5" sigma="0.5"/>
    <vType id="bike" vClass="bicycle" tau="1.5" sigma="0.5"/>
    <vType id="ped" vClass="pedestrian"/>
    <flow id="car_EW" type="car" begin="0" end="3600" probability="0.125" from="E_in" to="W_out" departLane="best" departSpeed="max"/>
    <flow id="car_EN" type="car" begin="0" end="3600" probability="0.062" from="E_in" to="N_out" departLane="best" departSpeed="max"/>
    <flow id="car_ES" type="car" begin="0" end="3600" probability="0.050" from="E_in" to="S_out" departLane="best" departSpeed="max"/>
    <flow id="car_WE" type="car" begin="0" end="3600" probability="0.125" from="W_in" to="E_out" departLane="best" departSpeed="max"/>
    <flow id="car_WS" type="car" begin="0" end="3600" probability="0.062" from="W_in" to="S_out" departLane="best" departSpeed="max"/>
    <flow id="car_WN" type="car" begin="0" end="3600" probability="0.050" from="W_in" to="N_out" departLane="best" departSpeed="max"/>
    <flow id="truck_WE" type="truck" begin="0" end="3600" probability="0.013" from="W_in" to="E_out" departLane="best" departSpeed="max"/>
    <flow id="truck_EW" type="truck" begin="0" end="3600" probability="0.013" from="E_in" to="W_out" departLane="best" departSpeed="max"/>
    <flow id="bike_WE" type="bike" begin="0" end="3600" probability="0.013" from="W_in" to="E_out" departLane="best" departSpeed="max"/>
    <personFlow id="ped_WE" type="ped" begin="0" end="3600" probability="0.030"><walk from="W_in" to="E_out"/></personFlow>
    <personFlow id="ped_EW" type="ped" begin="0" end="3600" probability="0.030"><walk from="E_in" to="W_out"/></personFlow>
    <personFlow id="ped_NS" type="ped" begin="0" end="3600" probability="0.030"><walk from="N_in" to="S_out"/></personFlow>
    <personFlow id="ped_SN" type="ped" begin="0" end="3600" probability="0.030"><walk from="S_in" to="N_out"/></personFlow>
    <personFlow id="ped_WN" type="ped" begin="0" end="3600" probability="0.020"><walk from="W_in" to="N_out"/></personFlow>
    <personFlow id="ped_ES" type="ped" begin="0" end="3600" probability="0.020"><walk from="E_in" to="S_out"/></personFlow>
</routes>
