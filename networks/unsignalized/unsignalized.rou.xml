<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim demand for unsignalized: spine through traffic, side-street crossing and turning at every junction, trucks, a bus, bikes.
     Flows use probability= (per second), so SUMO's seed varies the traffic. -->
<routes>
    <!-- vehicle types: SUMO Krauss with tau=1.5 (see docs: tau=1.0 inflates close-call rates) -->
    <vType id="car" vClass="passenger" tau="1.5" sigma="0.5"/>
    <vType id="truck" vClass="truck" tau="1.5" sigma="0.5"/>
    <vType id="bus" vClass="bus" tau="1.5" sigma="0.5"/>
    <vType id="bike" vClass="bicycle" tau="1.5" sigma="0.5"/>
    <flow id="car_WE" type="car" begin="0" end="3600" probability="0.070" from="W_P" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="car_EW" type="car" begin="0" end="3600" probability="0.070" from="E_A" to="P_W" departLane="best" departSpeed="max"/>
    <flow id="car_PNS" type="car" begin="0" end="3600" probability="0.020" from="PN_P" to="P_PS" departLane="best" departSpeed="max"/>
    <flow id="car_PSN" type="car" begin="0" end="3600" probability="0.020" from="PS_P" to="P_PN" departLane="best" departSpeed="max"/>
    <flow id="car_PN_E" type="car" begin="0" end="3600" probability="0.015" from="PN_P" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="car_PS_W" type="car" begin="0" end="3600" probability="0.015" from="PS_P" to="P_W" departLane="best" departSpeed="max"/>
    <flow id="car_W_PS" type="car" begin="0" end="3600" probability="0.015" from="W_P" to="P_PS" departLane="best" departSpeed="max"/>
    <flow id="car_E_PN" type="car" begin="0" end="3600" probability="0.015" from="E_A" to="P_PN" departLane="best" departSpeed="max"/>
    <flow id="car_TNS" type="car" begin="0" end="3600" probability="0.020" from="TN_T" to="T_TS" departLane="best" departSpeed="max"/>
    <flow id="car_TSN" type="car" begin="0" end="3600" probability="0.020" from="TS_T" to="T_TN" departLane="best" departSpeed="max"/>
    <flow id="car_TN_E" type="car" begin="0" end="3600" probability="0.015" from="TN_T" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="car_TS_W" type="car" begin="0" end="3600" probability="0.015" from="TS_T" to="P_W" departLane="best" departSpeed="max"/>
    <flow id="car_W_TS" type="car" begin="0" end="3600" probability="0.015" from="W_P" to="T_TS" departLane="best" departSpeed="max"/>
    <flow id="car_E_TN" type="car" begin="0" end="3600" probability="0.015" from="E_A" to="T_TN" departLane="best" departSpeed="max"/>
    <flow id="car_RNS" type="car" begin="0" end="3600" probability="0.020" from="RN_R" to="R_RS" departLane="best" departSpeed="max"/>
    <flow id="car_RSN" type="car" begin="0" end="3600" probability="0.020" from="RS_R" to="R_RN" departLane="best" departSpeed="max"/>
    <flow id="car_RN_E" type="car" begin="0" end="3600" probability="0.015" from="RN_R" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="car_RS_W" type="car" begin="0" end="3600" probability="0.015" from="RS_R" to="P_W" departLane="best" departSpeed="max"/>
    <flow id="car_W_RS" type="car" begin="0" end="3600" probability="0.015" from="W_P" to="R_RS" departLane="best" departSpeed="max"/>
    <flow id="car_E_RN" type="car" begin="0" end="3600" probability="0.015" from="E_A" to="R_RN" departLane="best" departSpeed="max"/>
    <flow id="car_ANS" type="car" begin="0" end="3600" probability="0.020" from="AN_A" to="A_AS" departLane="best" departSpeed="max"/>
    <flow id="car_ASN" type="car" begin="0" end="3600" probability="0.020" from="AS_A" to="A_AN" departLane="best" departSpeed="max"/>
    <flow id="car_AN_E" type="car" begin="0" end="3600" probability="0.015" from="AN_A" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="car_AS_W" type="car" begin="0" end="3600" probability="0.015" from="AS_A" to="P_W" departLane="best" departSpeed="max"/>
    <flow id="car_W_AS" type="car" begin="0" end="3600" probability="0.015" from="W_P" to="A_AS" departLane="best" departSpeed="max"/>
    <flow id="car_E_AN" type="car" begin="0" end="3600" probability="0.015" from="E_A" to="A_AN" departLane="best" departSpeed="max"/>
    <flow id="truck_WE" type="truck" begin="0" end="3600" probability="0.008" from="W_P" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="bus_EW" type="bus" begin="0" end="3600" probability="0.006" from="E_A" to="P_W" departLane="best" departSpeed="max"/>
    <flow id="bike_WE" type="bike" begin="0" end="3600" probability="0.005" from="W_P" to="A_E" departLane="best" departSpeed="max"/>
    <flow id="bike_RNS" type="bike" begin="0" end="3600" probability="0.005" from="RN_R" to="R_RS" departLane="best" departSpeed="max"/>
</routes>
