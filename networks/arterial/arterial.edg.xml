<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim: arterial edges <from>_<to> (3 lanes each way, 13.89 m/s, priority 3) and side streets
     (2 lanes each way, 11.11 m/s, priority 1). -->
<edges>
    <edge id="AW_J1" from="AW" to="J1" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J1_AW" from="J1" to="AW" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J1_J2" from="J1" to="J2" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J2_J1" from="J2" to="J1" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J2_J3" from="J2" to="J3" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J3_J2" from="J3" to="J2" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J3_AE" from="J3" to="AE" priority="3" numLanes="3" speed="13.89"/>
    <edge id="AE_J3" from="AE" to="J3" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J1N_J1" from="J1N" to="J1" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J1_J1N" from="J1" to="J1N" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J1S_J1" from="J1S" to="J1" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J1_J1S" from="J1" to="J1S" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J2N_J2" from="J2N" to="J2" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J2_J2N" from="J2" to="J2N" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J2S_J2" from="J2S" to="J2" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J2_J2S" from="J2" to="J2S" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J3N_J3" from="J3N" to="J3" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J3_J3N" from="J3" to="J3N" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J3S_J3" from="J3S" to="J3" priority="1" numLanes="2" speed="11.11"/>
    <edge id="J3_J3S" from="J3" to="J3S" priority="1" numLanes="2" speed="11.11"/>
</edges>
