<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim: spine edges (priority 3, 13.89 m/s, one lane each way) and side streets (priority 1,
     11.11 m/s, one lane each way). Ids: <from>_<to> with short names W P T R A E
     (P=J_priority, T=J_stop, R=J_rbl, A=J_allway) and side-street ends PN PS TN TS RN RS AN AS.
     All edges at J_rbl are a 30 km/h zone (8.33 m/s): at 13.89 m/s SUMO drivers brake hard for right-before-left. -->
<edges>
    <edge id="W_P" from="W" to="J_priority" priority="3" numLanes="1" speed="13.89"/>
    <edge id="P_W" from="J_priority" to="W" priority="3" numLanes="1" speed="13.89"/>
    <edge id="P_T" from="J_priority" to="J_stop" priority="3" numLanes="1" speed="13.89"/>
    <edge id="T_P" from="J_stop" to="J_priority" priority="3" numLanes="1" speed="13.89"/>
    <edge id="T_R" from="J_stop" to="J_rbl" priority="3" numLanes="1" speed="8.33"/>
    <edge id="R_T" from="J_rbl" to="J_stop" priority="3" numLanes="1" speed="8.33"/>
    <edge id="R_A" from="J_rbl" to="J_allway" priority="3" numLanes="1" speed="8.33"/>
    <edge id="A_R" from="J_allway" to="J_rbl" priority="3" numLanes="1" speed="8.33"/>
    <edge id="A_E" from="J_allway" to="E" priority="3" numLanes="1" speed="13.89"/>
    <edge id="E_A" from="E" to="J_allway" priority="3" numLanes="1" speed="13.89"/>
    <edge id="PN_P" from="PN" to="J_priority" priority="1" numLanes="1" speed="11.11"/>
    <edge id="P_PN" from="J_priority" to="PN" priority="1" numLanes="1" speed="11.11"/>
    <edge id="PS_P" from="PS" to="J_priority" priority="1" numLanes="1" speed="11.11"/>
    <edge id="P_PS" from="J_priority" to="PS" priority="1" numLanes="1" speed="11.11"/>
    <edge id="TN_T" from="TN" to="J_stop" priority="1" numLanes="1" speed="11.11"/>
    <edge id="T_TN" from="J_stop" to="TN" priority="1" numLanes="1" speed="11.11"/>
    <edge id="TS_T" from="TS" to="J_stop" priority="1" numLanes="1" speed="11.11"/>
    <edge id="T_TS" from="J_stop" to="TS" priority="1" numLanes="1" speed="11.11"/>
    <edge id="RN_R" from="RN" to="J_rbl" priority="1" numLanes="1" speed="8.33"/>
    <edge id="R_RN" from="J_rbl" to="RN" priority="1" numLanes="1" speed="8.33"/>
    <edge id="RS_R" from="RS" to="J_rbl" priority="1" numLanes="1" speed="8.33"/>
    <edge id="R_RS" from="J_rbl" to="RS" priority="1" numLanes="1" speed="8.33"/>
    <edge id="AN_A" from="AN" to="J_allway" priority="1" numLanes="1" speed="11.11"/>
    <edge id="A_AN" from="J_allway" to="AN" priority="1" numLanes="1" speed="11.11"/>
    <edge id="AS_A" from="AS" to="J_allway" priority="1" numLanes="1" speed="11.11"/>
    <edge id="A_AS" from="J_allway" to="AS" priority="1" numLanes="1" speed="11.11"/>
</edges>
