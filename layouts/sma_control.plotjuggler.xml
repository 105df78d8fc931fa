<?xml version='1.0' encoding='UTF-8'?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="sma_control" containers="1">
   <Container>
    <DockSplitter orientation="-" count="5" sizes="0.200000;0.200000;0.200000;0.200000;0.200000">
     <DockArea name="force and reference [N]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range top="1" left="0" right="1" bottom="0"/>
       <limitY/>
       <curve name="/force/wrench/force/z" color="#1f77b4"/>
       <curve name="/reference/data" color="#d62728"/>
       <curve name="controller/state/model_force" color="#1ac938"/>
      </plot>
     </DockArea>
     <DockArea name="current: command and applied [A]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range top="1" left="0" right="1" bottom="0"/>
       <limitY/>
       <curve name="/current_command/data" color="#1f77b4"/>
       <curve name="/current/data" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="gains">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range top="1" left="0" right="1" bottom="0"/>
       <limitY/>
       <curve name="controller/state/kp" color="#1f77b4"/>
       <curve name="controller/state/ki" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="scheduling and thermal state">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range top="1" left="0" right="1" bottom="0"/>
       <limitY/>
       <curve name="controller/state/chi" color="#1f77b4"/>
       <curve name="controller/state/a1" color="#d62728"/>
       <curve name="controller/state/theta" color="#1ac938"/>
      </plot>
     </DockArea>
     <DockArea name="saturated and enabled">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range top="1" left="0" right="1" bottom="0"/>
       <limitY/>
       <curve name="controller/state/saturated" color="#1f77b4"/>
       <curve name="controller/state/enabled" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <!-- ~/state arrives as a bare array (data[0..13]): each field used above is a
      named series computed from its column (sma_control STATE_FIELDS order) -->
 <customMathEquations>
  <snippet name="controller/state/chi">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[4]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/a1">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[5]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/kp">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[6]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/ki">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[7]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/saturated">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[9]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/enabled">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[10]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/theta">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[11]</linked_source>
   <additional_sources/>
  </snippet>
  <snippet name="controller/state/model_force">
   <global></global>
   <function>return value</function>
   <linked_source>/controller/state/data[13]</linked_source>
   <additional_sources/>
  </snippet>
 </customMathEquations>
 <snippets/>
</root>
