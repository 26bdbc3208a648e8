<edges>
    <!-- the roundabout, counter-clockwise -->
    <edge id="RE_RN" from="RE" to="RN" numLanes="1" shape="30,0 27.72,11.48 21.21,21.21 11.48,27.72 0,30"/>
    <edge id="RN_RW" from="RN" to="RW" numLanes="1" shape="0,30 -11.48,27.72 -21.21,21.21 -27.72,11.48 -30,0"/>
    <edge id="RW_RS" from="RW" to="RS" numLanes="1" shape="-30,0 -27.72,-11.48 -21.21,-21.21 -11.48,-27.72 0,-30"/>
    <edge id="RS_RE" from="RS" to="RE" numLanes="1" shape="0,-30 11.48,-27.72 21.21,-21.21 27.72,-11.48 30,0"/>
    <roundabout nodes="RE RN RW RS" edges="RE_RN RN_RW RW_RS RS_RE"/>
    <!-- arms: east-west avenue has two lanes each way, north-south streets one -->
    <edge id="EE_RE" from="EE" to="RE" numLanes="2"/>
    <edge id="RE_EE" from="RE" to="EE" numLanes="2"/>
    <edge id="WW_RW" from="WW" to="RW" numLanes="2"/>
    <edge id="RW_WW" from="RW" to="WW" numLanes="2"/>
    <edge id="NN_RN" from="NN" to="RN" numLanes="1"/>
    <edge id="RN_NN" from="RN" to="NN" numLanes="1"/>
    <edge id="SS_RS" from="SS" to="RS" numLanes="1"/>
    <edge id="RS_SS" from="RS" to="SS" numLanes="1"/>
    <!-- residential loop closing the north-east quarter -->
    <edge id="NN_NE" from="NN" to="NE" numLanes="1" speed="8.33"/>
    <edge id="NE_NN" from="NE" to="NN" numLanes="1" speed="8.33"/>
    <edge id="NE_EE" from="NE" to="EE" numLanes="1" speed="8.33"/>
    <edge id="EE_NE" from="EE" to="NE" numLanes="1" speed="8.33"/>
</edges>
