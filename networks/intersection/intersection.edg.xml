<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim: approaches <arm>_in have a sidewalk (lane 0), a straight/right lane (1), a straight lane (2)
     and a dedicated left-turn lane (3); exits <arm>_out have a sidewalk and two car lanes. 13.89 m/s. -->
<edges>
    <edge id="N_in" from="N" to="C" priority="2" numLanes="4" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
        <lane index="3" disallow="pedestrian"/>
    </edge>
    <edge id="N_out" from="C" to="N" priority="2" numLanes="3" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="E_in" from="E" to="C" priority="2" numLanes="4" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
        <lane index="3" disallow="pedestrian"/>
    </edge>
    <edge id="E_out" from="C" to="E" priority="2" numLanes="3" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="S_in" from="S" to="C" priority="2" numLanes="4" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
        <lane index="3" disallow="pedestrian"/>
    </edge>
    <edge id="S_out" from="C" to="S" priority="2" numLanes="3" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="W_in" from="W" to="C" priority="2" numLanes="4" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
        <lane index="3" disallow="pedestrian"/>
    </edge>
    <edge id="W_out" from="C" to="W" priority="2" numLanes="3" speed="13.89">
        <lane index="0" allow="pedestrian" width="2.0"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
</edges>
