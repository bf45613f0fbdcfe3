namespace cage::datasets {}
