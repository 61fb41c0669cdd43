<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim demand for grid: fringe-to-fringe flows over a third of the fringe pairs, trucks, buses, bikes.
     Flows use probability= (per second), so SUMO's seed varies the traffic. -->
<routes>
    <!-- vehicle types: SUMO Krauss with tau=1.5 (see docs: tau=1.0 inflates close-call rates) -->
    <vType id="car" vClass="passenger" tau="1.5" sigma="0.5"/>
    <vType id="truck" vClass="truck" tau="1.5" sigma="0.5"/>
    <vType id="bus" vClass="bus" tau="1.5" sigma="0.5"/>
    <vType id="bike" vClass="bicycle" tau="1.5" sigma="0.5"/>
    <flow id="car_left0_right0" type="car" begin="0" end="3600" probability="0.040" from="left0A0" to="C0right0" departLane="best" departSpeed="max"/>
    <flow id="car_left0_bottom0" type="car" begin="0" end="3600" probability="0.040" from="left0A0" to="A0bottom0" departLane="best" departSpeed="max"/>
    <flow id="car_left0_top0" type="car" begin="0" end="3600" probability="0.040" from="left0A0" to="A2top0" departLane="best" departSpeed="max"/>
    <flow id="car_left1_right1" type="car" begin="0" end="3600" probability="0.040" from="left1A1" to="C1right1" departLane="best" departSpeed="max"/>
    <flow id="car_left1_bottom1" type="car" begin="0" end="3600" probability="0.040" from="left1A1" to="B0bottom1" departLane="best" departSpeed="max"/>
    <flow id="car_left1_top1" type="car" begin="0" end="3600" probability="0.040" from="left1A1" to="B2top1" departLane="best" departSpeed="max"/>
    <flow id="car_left2_right2" type="car" begin="0" end="3600" probability="0.040" from="left2A2" to="C2right2" departLane="best" departSpeed="max"/>
    <flow id="car_left2_bottom2" type="car" begin="0" end="3600" probability="0.040" from="left2A2" to="C0bottom2" departLane="best" departSpeed="max"/>
    <flow id="car_left2_top2" type="car" begin="0" end="3600" probability="0.040" from="left2A2" to="C2top2" departLane="best" departSpeed="max"/>
    <flow id="car_right0_left0" type="car" begin="0" end="3600" probability="0.040" from="right0C0" to="A0left0" departLane="best" departSpeed="max"/>
    <flow id="car_right0_bottom0" type="car" begin="0" end="3600" probability="0.040" from="right0C0" to="A0bottom0" departLane="best" departSpeed="max"/>
    <flow id="car_right0_top0" type="car" begin="0" end="3600" probability="0.040" from="right0C0" to="A2top0" departLane="best" departSpeed="max"/>
    <flow id="car_right1_left1" type="car" begin="0" end="3600" probability="0.040" from="right1C1" to="A1left1" departLane="best" departSpeed="max"/>
    <flow id="car_right1_bottom1" type="car" begin="0" end="3600" probability="0.040" from="right1C1" to="B0bottom1" departLane="best" departSpeed="max"/>
    <flow id="car_right1_top1" type="car" begin="0" end="3600" probability="0.040" from="right1C1" to="B2top1" departLane="best" departSpeed="max"/>
    <flow id="car_right2_left2" type="car" begin="0" end="3600" probability="0.040" from="right2C2" to="A2left2" departLane="best" departSpeed="max"/>
    <flow id="car_right2_bottom2" type="car" begin="0" end="3600" probability="0.040" from="right2C2" to="C0bottom2" departLane="best" departSpeed="max"/>
    <flow id="car_right2_top2" type="car" begin="0" end="3600" probability="0.040" from="right2C2" to="C2top2" departLane="best" departSpeed="max"/>
    <flow id="car_bottom0_left0" type="car" begin="0" end="3600" probability="0.040" from="bottom0A0" to="A0left0" departLane="best" departSpeed="max"/>
    <flow id="car_bottom0_right0" type="car" begin="0" end="3600" probability="0.040" from="bottom0A0" to="C0right0" departLane="best" departSpeed="max"/>
    <flow id="car_bottom0_top0" type="car" begin="0" end="3600" probability="0.040" from="bottom0A0" to="A2top0" departLane="best" departSpeed="max"/>
    <flow id="car_bottom1_left1" type="car" begin="0" end="3600" probability="0.040" from="bottom1B0" to="A1left1" departLane="best" departSpeed="max"/>
    <flow id="car_bottom1_right1" type="car" begin="0" end="3600" probability="0.040" from="bottom1B0" to="C1right1" departLane="best" departSpeed="max"/>
    <flow id="car_bottom1_top1" type="car" begin="0" end="3600" probability="0.040" from="bottom1B0" to="B2top1" departLane="best" departSpeed="max"/>
    <flow id="car_bottom2_left2" type="car" begin="0" end="3600" probability="0.040" from="bottom2C0" to="A2left2" departLane="best" departSpeed="max"/>
    <flow id="car_bottom2_right2" type="car" begin="0" end="3600" probability="0.040" from="bottom2C0" to="C2right2" departLane="best" departSpeed="max"/>
    <flow id="car_bottom2_top2" type="car" begin="0" end="3600" probability="0.040" from="bottom2C0" to="C2top2" departLane="best" departSpeed="max"/>
    <flow id="car_top0_left0" type="car" begin="0" end="3600" probability="0.040" from="top0A2" to="A0left0" departLane="best" departSpeed="max"/>
    <flow id="car_top0_right0" type="car" begin="0" end="3600" probability="0.040" from="top0A2" to="C0right0" departLane="best" departSpeed="max"/>
    <flow id="car_top0_bottom0" type="car" begin="0" end="3600" probability="0.040" from="top0A2" to="A0bottom0" departLane="best" departSpeed="max"/>
    <flow id="car_top1_left1" type="car" begin="0" end="3600" probability="0.040" from="top1B2" to="A1left1" departLane="best" departSpeed="max"/>
    <flow id="car_top1_right1" type="car" begin="0" end="3600" probability="0.040" from="top1B2" to="C1right1" departLane="best" departSpeed="max"/>
    <flow id="car_top1_bottom1" type="car" begin="0" end="3600" probability="0.040" from="top1B2" to="B0bottom1" departLane="best" departSpeed="max"/>
    <flow id="car_top2_left2" type="car" begin="0" end="3600" probability="0.040" from="top2C2" to="A2left2" departLane="best" departSpeed="max"/>
    <flow id="car_top2_right2" type="car" begin="0" end="3600" probability="0.040" from="top2C2" to="C2right2" departLane="best" departSpeed="max"/>
    <flow id="car_top2_bottom2" type="car" begin="0" end="3600" probability="0.040" from="top2C2" to="C0bottom2" departLane="best" departSpeed="max"/>
    <flow id="truck_l1_r1" type="truck" begin="0" end="3600" probability="0.010" from="left1A1" to="C1right1" departLane="best" departSpeed="max"/>
    <flow id="truck_b1_t1" type="truck" begin="0" end="3600" probability="0.010" from="bottom1B0" to="B2top1" departLane="best" departSpeed="max"/>
    <flow id="bus_l0_t2" type="bus" begin="0" end="3600" probability="0.008" from="left0A0" to="C2top2" departLane="best" departSpeed="max"/>
    <flow id="bus_r2_b0" type="bus" begin="0" end="3600" probability="0.008" from="right2C2" to="A0bottom0" departLane="best" departSpeed="max"/>
    <flow id="bike_b0_t0" type="bike" begin="0" end="3600" probability="0.010" from="bottom0A0" to="A2top0" departLane="best" departSpeed="max"/>
    <flow id="bike_r0_l2" type="bike" begin="0" end="3600" probability="0.010" from="right0C0" to="A2left2" departLane="best" departSpeed="max"/>
</routes>
