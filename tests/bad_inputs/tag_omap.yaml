# expect: plant: the tag !!omap builds no plain data
name: x
plant: !!omap [{mass: 1}]
