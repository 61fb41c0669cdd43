<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim: four unsignalized junctions on one east-west spine, 200 m apart, each with a north and a south
     side street (150 m). J_priority: major (spine) / minor (side streets) priority; J_stop: priority with stop
     signs on the minor (side) approaches; J_rbl: right-before-left; J_allway: all-way stop. -->
<nodes>
    <node id="W" x="-200.0" y="0.0" type="priority"/>
    <node id="J_priority" x="0.0" y="0.0" type="priority"/>
    <node id="J_stop" x="200.0" y="0.0" type="priority_stop"/>
    <node id="J_rbl" x="400.0" y="0.0" type="right_before_left"/>
    <node id="J_allway" x="600.0" y="0.0" type="allway_stop"/>
    <node id="E" x="800.0" y="0.0" type="priority"/>
    <node id="PN" x="0.0" y="150.0" type="priority"/>
    <node id="PS" x="0.0" y="-150.0" type="priority"/>
    <node id="TN" x="200.0" y="150.0" type="priority"/>
    <node id="TS" x="200.0" y="-150.0" type="priority"/>
    <node id="RN" x="400.0" y="150.0" type="priority"/>
    <node id="RS" x="400.0" y="-150.0" type="priority"/>
    <node id="AN" x="600.0" y="150.0" type="priority"/>
    <node id="AS" x="600.0" y="-150.0" type="priority"/>
</nodes>
