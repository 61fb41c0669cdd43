<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim: 1 km east-west arterial AW-J1-J2-J3-AE with three signalized junctions J1, J2, J3 (250 m apart),
     each with a north and a south side street of 150 m (ends J1N, J1S, ...). -->
<nodes>
    <node id="AW" x="0.0" y="0.0" type="priority"/>
    <node id="J1" x="250.0" y="0.0" type="traffic_light" tl="J1"/>
    <node id="J2" x="500.0" y="0.0" type="traffic_light" tl="J2"/>
    <node id="J3" x="750.0" y="0.0" type="traffic_light" tl="J3"/>
    <node id="AE" x="1000.0" y="0.0" type="priority"/>
    <node id="J1N" x="250.0" y="150.0" type="priority"/>
    <node id="J1S" x="250.0" y="-150.0" type="priority"/>
    <node id="J2N" x="500.0" y="150.0" type="priority"/>
    <node id="J2S" x="500.0" y="-150.0" type="priority"/>
    <node id="J3N" x="750.0" y="150.0" type="priority"/>
    <node id="J3S" x="750.0" y="-150.0" type="priority"/>
</nodes>
